"""Evaluation driver: variants x trials, in parallel, then the report (see :mod:`caveat.eval`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from datetime import datetime
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from caveat.common.files import write_atomic
from caveat.common.parallel import run_all
from caveat.config import EvalConfig, compose, to_object
from caveat.errors import ConfigError
from caveat.eval.adapters import is_map_planner, planner_class
from caveat.eval.evaluations import load
from caveat.eval.splits import check_sealed

_POLICIES: dict = {}
# out_dir/partial_trials/: every finished trial of a running evaluation, so that the same command after an
# interruption flies only the rest (removed once the summary is written)
PARTIAL = "partial_trials"
# settings that cannot change a trial's record: an evaluation resumed with other values of them goes on
# (workers and runner only through the torch threads of a policy's trials, which the identity holds; the
# record folder only when nothing is recorded)
NOT_IDENTITY = ("out_dir", "workers", "runner", "progress", "trial_plots", "record_dir")


def resolve_checkpoint(c: EvalConfig) -> str:
    """The policy to evaluate: ``checkpoint`` (a run, a checkpoint file, a policy folder or a shipped
    policy's name), else the latest training run's newest intact checkpoint, else the task's shipped
    policy (``caveat-small`` for exploration)."""
    from caveat.common.tasks import task
    from caveat.train.checkpoint import CheckpointError, usable
    from caveat.train.sources import policy_folder, shipped
    from caveat.train.trainer import latest_run

    if c.checkpoint:
        folder = policy_folder(c.checkpoint)
        return str(folder) if folder is not None else usable(c.checkpoint)
    run = latest_run(c.runs_dir)
    if run is not None:
        return usable(run)
    default = task(c.task).pretrained
    if default is not None and default in shipped():
        return str(policy_folder(default))
    raise CheckpointError(f"no checkpoint= given, no training run in {c.runs_dir} and no shipped policy for task "
                          f"{c.task!r}: train one with python -m caveat.train, or pass checkpoint=PATH")


def checkpoint_of(c: EvalConfig) -> str | None:
    """The checkpoint a variant evaluates: its named ``policy`` of ``checkpoints``, else ``checkpoint`` /
    the latest run; None for planners without a policy."""
    if c.planner != "caveat":
        return None
    if c.policy:
        from caveat.train.checkpoint import CheckpointError, usable

        try:
            return usable(c.checkpoints[c.policy])
        except CheckpointError as e:
            raise CheckpointError(f"checkpoints.{c.policy}: {e}; train it (docs/servoing.md) or set "
                                  f"checkpoints.{c.policy}=RUN_DIR") from e
    return resolve_checkpoint(c)


def weights_sha256(path: str | None) -> str | None:
    """SHA-256 of the weights a variant flew: a checkpoint file, or a policy folder's ``model.safetensors``
    (None for planners without a policy). A summary's paths can be machine-local; the digest ties it to
    the exact weights."""
    if path is None:
        return None
    f = Path(path)
    with open(f / "model.safetensors" if f.is_dir() else f, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def variants(c: EvalConfig) -> dict[str, EvalConfig]:
    if not c.ablation.variants:
        return {c.planner: c}
    base = OmegaConf.structured(c)
    out = {}
    for name, over in c.ablation.variants.items():
        dot = OmegaConf.from_dotlist([f"{k}={v}" for k, v in over.items()])
        out[name] = to_object(OmegaConf.merge(base, dot))
    return out


def _policy(checkpoint: str | None):
    if checkpoint is None:
        return None
    if checkpoint not in _POLICIES:
        from caveat.train.sources import load_policy

        _POLICIES.clear()
        _POLICIES[checkpoint] = load_policy(checkpoint)
    return _POLICIES[checkpoint]


def _trial(cfg_yaml: str, name: str, index: int, checkpoint: str | None, threads: int) -> tuple[str, dict]:
    """One trial of one variant (runs in a worker)."""
    import torch

    torch.set_num_threads(threads)
    c = compose(EvalConfig, OmegaConf.create(cfg_yaml))
    if "image" not in getattr(planner_class(c.planner), "reads", ("image",)):
        c.sensors.camera.enabled = False  # a planner that reads no image needs no camera (nor its GL context)
    return name, load(c.task).run_trial(c, index, _policy(checkpoint))


def evaluate(c: EvalConfig) -> tuple[Path, dict]:
    """Every variant's trials, then the task's summary, report and pictures in ``out_dir``."""
    from caveat.geometry.embree import resolve_backend

    task = load(c.task)
    vs = variants(c)
    for v in vs.values():
        planner_class(v.planner)  # an unknown planner fails here, before any trial
    ckpts = {name: checkpoint_of(v) for name, v in vs.items()}
    label = c.ablation.name or c.planner
    out = Path(c.out_dir or Path(c.runs_dir) / "eval" / f"{datetime.now():%Y%m%d-%H%M%S}_{c.env.family}_{label}")
    if c.record != "none":  # each variant's trials in a folder of their own, naming the policy they flew
        from caveat.common.tasks import resolve
        from caveat.eval.trial import RECORDERS

        extra = {"bag": "deploy", "rerun": "viz"}[c.record]
        try:
            resolve(RECORDERS[c.record])
            if c.record == "rerun":
                import rerun  # noqa: F401
        except ImportError as e:
            raise ConfigError(f"record={c.record} needs the [{extra}] extra (pip install -e .[{extra}]): {e}") from e
        for name, v in vs.items():
            v.record_dir = str(Path(c.record_dir or out / {"bag": "bags", "rerun": "rerun"}[c.record]) / name)
            v.checkpoint = ckpts[name] or v.checkpoint
    check_sealed(c)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        results = _run_trials(c, vs, ckpts, out)
    finally:  # an evaluation that failed before any trial finished leaves no folder behind
        partial = out / PARTIAL
        if partial.is_dir() and not any(partial.glob("*/trial_*.json")):
            shutil.rmtree(partial, ignore_errors=True)
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
    summary = task.summarize(results, vs, c)
    digests = {p: weights_sha256(p) for p in set(ckpts.values())}  # variants often share one checkpoint
    summary.update(task=c.task, env=c.env.family, seed=c.seed, checkpoint=next((k for k in ckpts.values() if k), None),
                   checkpoints=ckpts, weights_sha256={k: digests[v] for k, v in ckpts.items()},
                   inference={k: dataclasses.asdict(v.inference) for k, v in vs.items() if ckpts[k]},
                   # the map-based planners' settings: the expert's defaults have changed between studies
                   expert={k: dataclasses.asdict(planner_class(v.planner).flown(v)) for k, v in vs.items()
                           if is_map_planner(v.planner)},
                   title=f"{c.env.family}: {label} ({trials_label(c)}, seed {c.seed})",
                   protocol={"layouts": c.layouts, "starts": c.starts, "first_layout": c.first_layout,
                             "layout_seeds": c.layout_seeds, "max_distance": c.max_distance,
                             "max_steps": c.max_steps},
                   ray_backend=resolve_backend(c.sensors.ray_backend, c.env.family == "mesh"),
                   **({"mesh": Path(c.env.mesh.path).name} if c.env.family == "mesh" else {}),
                   **({"final": True} if c.final else {}))
    task.write(out, summary)
    task.pictures(c, vs, results, out)
    shutil.rmtree(out / PARTIAL, ignore_errors=True)  # the summary holds every trial now
    return out, summary


def trials_label(c: EvalConfig) -> str:
    if c.layouts == 1 and c.layout_seeds == "index":
        return f"{c.starts} trials on layout {c.layout_of(0)}"
    if c.layout_seeds == "trial":
        return f"{c.n_trials} trials, a layout each"
    return f"{c.layouts} layouts x {c.starts} starts"


def _run_trials(c: EvalConfig, vs: dict, ckpts: dict, out: Path) -> dict[str, list[dict]]:
    """Every variant's trials (in parallel per ``runner``/``workers``), sorted by trial index."""
    print(f"evaluating {', '.join(vs)} on {c.env.family} ({c.layouts} layouts x {c.starts} starts each) -> {out}")
    for k in dict.fromkeys(x for x in ckpts.values() if x):
        print(f"checkpoint: {k} ({', '.join(n for n, x in ckpts.items() if x == k)})")
    import torch

    # grouped by checkpoint, so that a worker loads each policy once; one torch thread per worker process,
    # or two in this process (fewer where it was given fewer, e.g. by OMP_NUM_THREADS)
    threads = 1 if c.workers > 1 or c.runner == "ray" else min(2, torch.get_num_threads())
    jobs = [(OmegaConf.to_yaml(OmegaConf.structured(v)), name, i, ckpts[name], threads)
            for name, v in sorted(vs.items(), key=lambda kv: str(ckpts[kv[0]])) for i in range(c.n_trials)]
    results: dict[str, list[dict]] = {name: [] for name in vs}
    partial = out / PARTIAL
    done = _finished_trials(partial, _identities(vs, ckpts, threads))
    if done:
        print(f"resuming: {len(done)} of {len(jobs)} trials already flown ({partial})")
    elif len(jobs) > 1:
        print(f"if interrupted, the same command with out_dir={out} flies only the missing trials")
    for (name, _), r in done.items():
        results[name].append(r)
    jobs = [j for j in jobs if (j[1], j[2]) not in done]
    own = torch.get_num_threads()  # a single job runs in this process (run_all), with a worker's threads
    try:
        for name, r in run_all(_trial, jobs, c.runner, c.workers, desc="trials", unit="trial", show=c.progress,
                               label=lambda j: f"{j[1]} trial {j[2]}",
                               on_result=lambda j, r: _keep_trial(partial, *r)):
            results[name].append(r)
    finally:
        torch.set_num_threads(own)
    for trials in results.values():
        trials.sort(key=lambda r: r["index"])
    return results


def _flat(d: dict, prefix: str = "") -> dict:
    """A nested config dict as ``{"a.b": value}``, its values as JSON reads them back."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out |= _flat(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = json.loads(json.dumps(v, default=str))
    return out


def _identities(vs: dict[str, EvalConfig], ckpts: dict[str, str | None], threads: int) -> dict[str, dict]:
    """Per variant, what determines its trials' records: its settings (less ``NOT_IDENTITY``; the record
    folder only when trials are recorded), its policy's weights and the torch threads a policy runs on."""
    out = {}
    for name, v in vs.items():
        d = _flat(OmegaConf.to_container(OmegaConf.structured(v), resolve=True))
        for key in NOT_IDENTITY:
            if key != "record_dir" or v.record == "none":
                d.pop(key, None)
        d["weights_sha256"] = weights_sha256(ckpts[name])
        if ckpts[name]:
            d["torch_threads"] = threads
        out[name] = d
    return out


def _differences(stored: dict, now: dict) -> list[str]:
    """The settings in which two variants' identities differ; one added to the code since (absent from
    ``stored``) counts only away from its default, one removed since only where it was on."""
    from caveat.expert.collect import REMOVED_OFF

    defaults = _flat(OmegaConf.to_container(OmegaConf.structured(EvalConfig), resolve=True))
    bad = []
    for k in set(stored) | set(now):
        if k in stored and k in now:
            same = stored[k] == now[k]
        elif k in now:
            same = k in defaults and now[k] == defaults[k]
        else:
            off = REMOVED_OFF.get(tuple(k.split(".")))
            same = off is not None and off(stored[k])
        if not same:
            bad.append(k)
    return sorted(bad)


def _code_version() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "-C", str(Path(__file__).parent), "describe", "--always", "--dirty"],
                              capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        from caveat import __version__

        return __version__


def _finished_trials(partial: Path, identities: dict[str, dict]) -> dict[tuple[str, int], dict]:
    """The trials an interrupted run of this evaluation kept in ``partial`` (none if it holds none). The
    folder is refused if another evaluation wrote them; a resume by other code is said."""
    ident = partial / "identity.json"
    trials = sorted(partial.glob("*/trial_*.json"))
    if not trials:  # nothing kept (or a first attempt that failed before any trial finished): start afresh
        partial.mkdir(parents=True, exist_ok=True)
        _write_json(ident, {"code": _code_version(), "variants": identities})
        return {}
    try:
        stored = json.loads(ident.read_text())
        variants = stored["variants"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"{ident} is missing or unreadable ({e!r}): remove {partial} to fly every trial "
                          "again, or give another out_dir") from e
    differ = {name: _differences(variants[name], identities[name]) if name in variants else ["(not flown there)"]
              for name in identities}
    differ = {k: v for k, v in differ.items() if v} | {k: ["(not flown here)"] for k in variants if k not in identities}
    if differ:
        what = "; ".join(f"{k}: {', '.join(v[:6])}{' ...' if len(v) > 6 else ''}" for k, v in sorted(differ.items()))
        raise ConfigError(f"{partial} holds the trials of another evaluation ({what}): give another out_dir, or "
                          "remove that folder to start again")
    code = _code_version()
    if stored.get("code") != code:
        print(f"note: the kept trials were flown by code {stored.get('code')}, the rest fly with {code}")
    done = {}
    for f in trials:
        try:
            r = json.loads(f.read_text())
        except (OSError, ValueError):  # a trial file cut short by the interruption: it is flown again
            continue
        done[(f.parent.name, int(r["index"]))] = r
    return done


def _keep_trial(partial: Path, name: str, record: dict) -> None:
    (partial / name).mkdir(parents=True, exist_ok=True)
    _write_json(partial / name / f"trial_{record['index']:04d}.json", record)


def _plain(x):
    """JSON for numpy values (exact: a float64 prints as the same float)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"a trial record holds a {type(x).__name__}")


def _write_json(path: Path, obj) -> None:
    write_atomic(path, json.dumps(obj, default=_plain).encode())
