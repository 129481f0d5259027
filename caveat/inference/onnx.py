"""ONNX inference (docs/deployment.md, "ONNX"): the policy's three networks as ONNX graphs, and a
policy that runs them with onnxruntime behind the planner (``inference.backend=onnx``).

The graphs, each at batch 1 (one UAV, one decision):

- ``encoder.onnx``: ``points`` (1, N, 3) float32 (sensor frame, m), ``image`` (1, H, W) uint8, ``pose``
  (1, 7) -> ``z`` (1, z_dim); the input scaling is inside the graph.
- ``gru.onnx``: ``z_window`` (1, W, z_dim) -> ``h`` (1, h_dim), from a zero state.
- ``denoiser.onnx``: ``x`` (1, H, 4) normalized plan, ``timestep`` (1,) int64, ``h`` (1, h_dim) ->
  ``eps`` (1, H, 4).

A policy with a trail (``model.trail`` M > 0) has a fourth graph, ``trail.onnx``: ``trail`` (1, M, 4)
float32 (m) and ``trail_valid`` (1, M) bool -> ``dh`` (1, h_dim), added to the GRU graph's ``h``.

``manifest.json`` beside them names the policy they were exported from (a digest of its weights), their
shapes and each graph file's SHA-256; loading them for another policy, or with a graph file that is not
the one exported with the manifest (copied from another export, damaged), is refused. The sampling
loop (DDIM or DDPM scheduler, rolling initialisation, SDF guidance) stays the planner's own, so the ONNX
backend gives the torch backend's plans up to float rounding (tests/inference/test_onnx.py: within 1e-4 m).
"""

from __future__ import annotations

import hashlib
import io
import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from caveat.errors import CheckpointError, ConfigError
from caveat.models.policy import ACTION_DIM, DiffusionPolicy, ObservationStep
from caveat.models.unet import dense_convolutions

GRAPHS = ("encoder", "gru", "denoiser")  # and "trail" for a policy with one: graphs_of
MANIFEST = "manifest.json"
FORMAT = "caveat-onnx/2"  # /2: the manifest holds each graph file's SHA-256 ("graphs")
OPSET = 18
MANIFEST_KEYS = ("policy_digest", "points_shape", "image_shape", "graphs")  # what loading reads


def graphs_of(policy: DiffusionPolicy) -> tuple[str, ...]:
    """The graphs an export of ``policy`` holds."""
    return GRAPHS + (("trail",) if policy.cfg.trail else ())


def policy_digest(policy: DiffusionPolicy) -> str:
    """A digest of the policy's weights and buffers (what an export must match)."""
    h = hashlib.sha256()
    for k, v in sorted(policy.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def observation_shapes(policy: DiffusionPolicy) -> tuple[tuple[int, int], tuple[int, int]]:
    """The scan (N, 3) and image (H, W) shapes the policy was trained on (from its checkpoint)."""
    data = getattr(policy, "checkpoint", {}).get("data", {})
    if "points_shape" not in data or "image_shape" not in data:
        raise CheckpointError("the policy does not record the observation shapes it was trained on "
                              "(points_shape, image_shape): it cannot be exported at fixed shapes")
    return tuple(data["points_shape"]), tuple(data["image_shape"])


class _Gru(nn.Module):
    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.gru = policy.gru

    def forward(self, z_window):
        return self.gru(z_window)[1][-1]


class _Denoiser(nn.Module):
    """The U-Net with its convolutions as matrix products at the policy's horizon: one MatMul per
    convolution instead of onnxruntime's Conv kernels (the torch backend keeps its convolutions, so
    that its plans stay bit-identical: ``DiffusionPolicy._denoiser``)."""

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.unet = dense_convolutions(policy.unet, policy.cfg.horizon)

    def forward(self, x, timestep, h):
        return self.unet(x, timestep, h)


def _export(module: nn.Module, args: tuple, names: list[str], output: str) -> bytes:
    import logging

    buf = io.BytesIO()
    quiet = logging.getLogger("torch.onnx")
    level, quiet.level = quiet.level, logging.ERROR  # it warns about every torchvision op it skips
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(module.eval(), args, buf, dynamo=True, opset_version=OPSET, input_names=names,
                              output_names=[output], verbose=False)
    finally:
        quiet.level = level
    return buf.getvalue()


def export_graphs(policy: DiffusionPolicy) -> dict[str, bytes]:
    """The three ONNX graphs of ``policy`` (see the module docstring), serialized, and the manifest."""
    import contextlib

    (n, _), (ih, iw) = observation_shapes(policy)
    m = policy.cfg
    policy = policy.cpu().eval()
    ex = {
        "encoder": ((torch.zeros(1, n, 3), torch.zeros(1, ih, iw, dtype=torch.uint8), torch.zeros(1, 7)),
                    ["points", "image", "pose"], "z"),
        "gru": ((torch.zeros(1, m.window, m.z_dim),), ["z_window"], "h"),
        "denoiser": ((torch.zeros(1, m.horizon, ACTION_DIM), torch.zeros(1, dtype=torch.int64),
                      torch.zeros(1, m.h_dim)), ["x", "timestep", "h"], "eps"),
        "trail": ((torch.zeros(1, m.trail, 4), torch.ones(1, m.trail, dtype=torch.bool)), ["trail", "trail_valid"],
                  "dh"),
    }
    wrap = {"encoder": ObservationStep, "gru": _Gru, "denoiser": _Denoiser,
            "trail": lambda p: p.trail_encoder}  # it takes metres: its scaling is inside
    out = {}
    # the exporter prints its progress; keep a caller's output clean
    with contextlib.redirect_stdout(io.StringIO()), torch.no_grad():
        for name in graphs_of(policy):
            args, names, output = ex[name]
            out[name] = _export(wrap[name](policy), args, names, output)
    manifest = {"format": FORMAT, "policy_digest": policy_digest(policy), "opset": OPSET,
                "points_shape": [n, 3], "image_shape": [ih, iw], "window": m.window, "horizon": m.horizon,
                "z_dim": m.z_dim, "h_dim": m.h_dim, "model": m.name, "trail": m.trail, "trail_stride": m.trail_stride,
                "graphs": {f"{g}.onnx": hashlib.sha256(out[g]).hexdigest() for g in graphs_of(policy)}}
    out[MANIFEST] = json.dumps(manifest, indent=1).encode()
    return out


def write_graphs(graphs: dict[str, bytes], out: str | Path) -> Path:
    """Write ``graphs`` (from :func:`export_graphs`) into the folder ``out``: each file whole or not at all
    (a temporary file renamed over it), the manifest last; an :class:`~caveat.errors.OutputError` when
    ``out`` cannot be written (checked before the first file) or fills up."""
    from caveat.common.files import writable_dir, write_atomic

    out = writable_dir(out, "the ONNX export folder")
    for name, blob in sorted(graphs.items(), key=lambda kv: kv[0] == MANIFEST):  # the manifest last
        write_atomic(out / (name if name == MANIFEST else f"{name}.onnx"), blob)
    return out


def _manifest(path: Path) -> dict:
    """The manifest at ``path``, or a :class:`~caveat.errors.CheckpointError` saying what is wrong with it."""
    try:
        manifest = json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path} is damaged (not JSON: {e}): export the policy again with python -m "
                              "caveat.deploy.export POLICY --out DIR") from None
    if not isinstance(manifest, dict):
        raise CheckpointError(f"{path} is damaged (not a JSON object): export the policy again")
    if manifest.get("format") != FORMAT or not all(k in manifest for k in MANIFEST_KEYS):
        raise CheckpointError(f"{path} is of format {manifest.get('format')!r}, not {FORMAT!r} (an export by an "
                              "older caveat records no SHA-256 of its graph files): export the policy again with "
                              "python -m caveat.deploy.export POLICY --out DIR")
    return manifest


def read_graphs(folder: str | Path, policy: DiffusionPolicy) -> dict[str, bytes]:
    """The graphs of an export folder, checked against ``policy`` (its weights digest) and against the
    manifest (each graph file's SHA-256)."""
    folder = Path(folder)
    if not (folder / MANIFEST).is_file():
        raise CheckpointError(f"{folder} is not an ONNX export of caveat (no {MANIFEST}); write one with "
                              "python -m caveat.deploy.export POLICY --out DIR")
    manifest = _manifest(folder / MANIFEST)
    if manifest.get("policy_digest") != policy_digest(policy):
        raise CheckpointError(f"{folder} was exported from another policy (weights digest "
                              f"{manifest.get('policy_digest')}, this policy's {policy_digest(policy)}): export "
                              "this one again")
    missing = [g for g in graphs_of(policy) if not (folder / f"{g}.onnx").is_file()]
    if missing:
        raise CheckpointError(f"{folder} lacks {', '.join(f'{g}.onnx' for g in missing)}")
    graphs = {g: (folder / f"{g}.onnx").read_bytes() for g in graphs_of(policy)}
    for g, blob in graphs.items():
        sha, recorded = hashlib.sha256(blob).hexdigest(), manifest["graphs"].get(f"{g}.onnx")
        if sha != recorded:
            raise CheckpointError(f"{folder / f'{g}.onnx'} is not the graph exported with {MANIFEST} (SHA-256 "
                                  f"{sha[:16]}..., the manifest's {str(recorded)[:16]}...): copied from another "
                                  "export or damaged; export the policy again")
    return graphs | {MANIFEST: (folder / MANIFEST).read_bytes()}


def _session(blob: bytes, threads: int, name: str = "an ONNX graph"):
    import onnxruntime as ort
    from onnxruntime.capi import onnxruntime_pybind11_state as state

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    # what onnxruntime raises for a graph it cannot load (none of them derives from a built-in error)
    unloadable = tuple(getattr(state, n) for n in ("InvalidProtobuf", "InvalidGraph", "InvalidArgument", "Fail",
                                                    "NotImplemented", "RuntimeException") if hasattr(state, n))
    try:
        return ort.InferenceSession(blob, opts, providers=["CPUExecutionProvider"])
    except unloadable as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{name} cannot be loaded by onnxruntime ({type(e).__name__}: {first}): export the "
                              "policy again") from None


class OnnxPolicy(DiffusionPolicy):
    """``policy`` with its encoder, GRU and denoiser run by onnxruntime (batch 1), ``threads`` intra-op
    threads per session (default 1). The normaliser, the action frame and the schedulers are the torch
    policy's own, so the sampling loop is unchanged."""

    def __init__(self, policy: DiffusionPolicy, graphs: dict[str, bytes], threads: int | None = None,
                 folder: str | Path | None = None) -> None:
        super().__init__(policy.cfg)
        self.load_state_dict(policy.state_dict())
        self.checkpoint = getattr(policy, "checkpoint", {})
        self.eval()
        # one intra-op thread by default: at batch 1 each node's work is too small to split, and two
        # threads cost the planner step 2.3x (47 against 21 ms, 2-core AMD EPYC, docs/benchmarks.md)
        n = threads or 1
        where = (lambda g: str(Path(folder) / f"{g}.onnx")) if folder is not None else (lambda g: f"the {g} graph")
        self.sessions = {g: _session(graphs[g], n, where(g)) for g in graphs_of(policy)}
        manifest = json.loads(graphs[MANIFEST])
        self.points_shape, self.image_shape = tuple(manifest["points_shape"]), tuple(manifest["image_shape"])

    def _run(self, graph: str, **inputs: torch.Tensor) -> torch.Tensor:
        feed = {k: v.detach().cpu().numpy() for k, v in inputs.items()}
        return torch.from_numpy(self.sessions[graph].run(None, feed)[0])

    def encode(self, points, image, pose, valid=None) -> torch.Tensor:
        if valid is not None or pose.shape[:-1] != (1,):
            raise ValueError("the ONNX backend encodes one observation at a time (batch 1, no validity mask)")
        if tuple(points.shape[1:]) != self.points_shape or tuple(image.shape[1:]) != self.image_shape:
            raise ValueError(f"the ONNX graphs take points {self.points_shape} and images {self.image_shape}, got "
                             f"{tuple(points.shape[1:])} and {tuple(image.shape[1:])}")
        return self._run("encoder", points=points.float(), image=image.to(torch.uint8), pose=pose.float())

    def encode_one(self, points, image, pose) -> torch.Tensor:
        return self.encode(points, image, pose)

    def state(self, z_window: torch.Tensor, trail: torch.Tensor | None = None,
              trail_valid: torch.Tensor | None = None) -> torch.Tensor:
        h = self._run("gru", z_window=z_window.float())
        if self.trail_encoder is None:
            return h
        self.check_trail(trail, trail_valid)
        return h + self._run("trail", trail=trail.float(), trail_valid=trail_valid.to(torch.bool))

    def denoiser(self, h: torch.Tensor, timesteps: torch.Tensor) -> Callable[[torch.Tensor, int], torch.Tensor]:
        if h.shape[0] != 1:
            raise ValueError("the ONNX backend plans one state at a time (batch 1)")
        steps = [t.reshape(1).to(torch.int64) for t in timesteps]
        return lambda x, i: self._run("denoiser", x=x.float(), timestep=steps[i], h=h.float())

    def loss(self, *args, **kwargs):
        raise ConfigError("an ONNX policy plans only; train the torch policy")


def onnx_policy(policy: DiffusionPolicy, folder: str | Path | None = None, threads: int | None = None) -> OnnxPolicy:
    """``policy`` on onnxruntime, from the export in ``folder`` (checked against it), or exported now."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError as e:
        raise ConfigError("inference.backend=onnx needs onnxruntime: pip install -e .[deploy]") from e
    if folder is not None:
        return OnnxPolicy(policy, read_graphs(folder, policy), threads, folder)
    t0 = time.perf_counter()
    graphs = export_graphs(policy)
    print(f"exported the policy to ONNX in {time.perf_counter() - t0:.1f} s (python -m caveat.deploy.export writes "
          "the graphs once; inference.onnx_dir loads them)", flush=True)
    return OnnxPolicy(policy, graphs, threads)
