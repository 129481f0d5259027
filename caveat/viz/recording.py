"""Rerun recordings (``.rrd``) of evaluation trials and demonstrations (the ``[viz]`` extra).

One recording per trial or episode, opened with ``rerun FILE.rrd``. Entities (world frame, metres):

| entity | archetype | what |
|---|---|---|
| ``world`` | ViewCoordinates, static | z up |
| ``world/scene`` | Mesh3D, static | the scene's solids as triangles, the ceiling left out |
| ``world/os2`` | Points3D | the OS-2 points of the step (after FPS), in the world frame |
| ``world/uav`` | Points3D + Arrows3D | the UAV and its heading |
| ``world/trajectory`` | LineStrips3D | the path flown so far |
| ``world/plan`` | LineStrips3D + Points3D | the step's 8-waypoint plan (from the UAV) |
| ``world/plan_unguided`` | LineStrips3D | the same sample without SDF guidance, where guidance moved it |
| ``world/waypoint`` | Points3D | the waypoint executed |
| ``camera/image`` | Image | the grey camera |
| ``sdf/slice`` | Image | the local SDF of the step's scan (``inference.guidance``), blue inside, red near walls |
| ``metrics/coverage`` | Scalars | coverage (%) after the step, at the distance flown after it |
| ``events/fallback`` | TextLog | each invalid-motion fallback (evaluations) |
| ``events/perturbed`` | TextLog | each step whose waypoint noise injection moved (demonstrations) |
| ``trial`` | TextDocument, static | the trial's description (Markdown: a table, nested settings as JSON) |

The file also holds the layout the viewer opens with (a blueprint, :mod:`caveat.viz.blueprint`): the
3-D ``world``, the camera and the SDF slice in two 2-D views, the coverage plot, the trial's text.

Timelines: ``step`` (decision step) and ``distance_cm`` (distance flown, cm), so the coverage plot
reads against distance as the protocol's curve does. A step's sensor data and plan sit at the
distance flown before it, its coverage at the distance after it.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from caveat.errors import ConfigError, OutputError
from caveat.geometry.transforms import rot_z
from caveat.viz.blueprint import trial_blueprint

SDF_RANGE = 1.0  # m: the SDF slice's colour scale saturates at +-1 m
GUIDED_M = 0.01  # m: the unguided plan is shown where guidance moved a waypoint by more than this
APPLICATION_ID = "caveat"  # the Rerun application id of every recording caveat writes
RRD_MAGIC = b"RRF"  # a Rerun recording file starts with it (RRF2: the current file format)
HEADER_BYTES = 8192  # the recording's first message (its store info) lies within this much of the start


def written_by_caveat(path: str | Path) -> bool:
    """Whether the file ``path`` is a Rerun recording that caveat wrote: Rerun's magic bytes, then the
    store info naming the application id ``caveat`` (a length-prefixed string in its first message)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(HEADER_BYTES)
    except OSError:
        return False
    app = APPLICATION_ID.encode()
    return head.startswith(RRD_MAGIC) and bytes([len(app)]) + app in head


def check_writable(path: str | Path) -> None:
    """Refuse to overwrite a file caveat did not write (the project rule: no command overwrites a file it
    did not create): an existing ``path`` must be an earlier caveat recording."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a folder; name the .rrd file to write")
    if path.exists() and not written_by_caveat(path):
        raise ConfigError(f"{path} exists and is not a recording caveat wrote: it is never overwritten "
                          "(choose another path, or remove the file)")


def _rerun():
    try:
        import rerun as rr
    except ImportError as e:
        raise ConfigError(f"Rerun recordings need the [viz] extra: pip install -e .[viz] ({e})") from e
    return rr


def sdf_image(values: np.ndarray) -> np.ndarray:
    """An SDF grid (nx, ny), metres, as an RGB image (ny, nx, 3) with y up: red at walls, white at
    ``SDF_RANGE`` and beyond, blue inside obstacles."""
    v = np.clip(np.asarray(values, float) / SDF_RANGE, -1, 1).T[::-1]
    out = np.empty((*v.shape, 3))
    pos, neg = np.clip(v, 0, 1), np.clip(-v, 0, 1)
    out[..., 0] = np.where(v >= 0, 1.0, 1.0 - neg)
    out[..., 1] = np.where(v >= 0, pos, 1.0 - neg)
    out[..., 2] = np.where(v >= 0, pos, 1.0)
    return (255 * out).astype(np.uint8)


def trial_text(meta: dict[str, Any]) -> str:
    """The trial's description as Markdown: a table of its plain values, then each nested one (the
    inference settings) as a JSON block."""
    plain = {k: v for k, v in meta.items() if not isinstance(v, (dict, list))}
    lines = ["| | |", "|---|---|", *(f"| {k} | `{v}` |" for k, v in plain.items())]
    for k, v in meta.items():
        if k not in plain:
            lines += ["", f"**{k}**", "", "```json", json.dumps(v, indent=1, default=str), "```"]
    return "\n".join(lines)


class TrialRecording:
    """Writes one ``.rrd`` file; every array in the world frame."""

    def __init__(self, path: str | Path, meta: dict[str, Any], mesh: tuple[np.ndarray, np.ndarray] | None,
                 key: str = "the recording's folder") -> None:
        """``key``: the setting that chose ``path`` (``--out``, ``record_dir``), named by the errors."""
        from caveat.common.files import writable_dir

        rr = self.rr = _rerun()
        self.path = Path(path)
        check_writable(self.path)
        writable_dir(self.path.parent, key)  # an OutputError naming key, not a traceback
        # one id per file: trials of two variants (trial_000.rrd in two folders) open as two recordings
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(self.path.resolve()))
        try:  # the layout it opens with (caveat/viz/blueprint.py) is saved in the file
            self.rec.save(str(self.path), default_blueprint=trial_blueprint(None if mesh is None else mesh[0]))
        except RuntimeError as e:  # Rerun's own: "Failed to create file: ..."
            raise OutputError(f"cannot write the recording {self.path}: {(str(e).splitlines() or [''])[0]}") from e
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("trial", rr.TextDocument(trial_text(meta), media_type="text/markdown"), static=True)
        if mesh is not None:
            v, f = mesh
            self.rec.log("world/scene", rr.Mesh3D(vertex_positions=np.asarray(v, np.float32),
                                                  triangle_indices=np.asarray(f, np.uint32),
                                                  albedo_factor=[0.75, 0.75, 0.8, 0.35]), static=True)
        self.track: list[np.ndarray] = []

    def step(self, k: int, distance: float, pose: np.ndarray, points: np.ndarray, image: np.ndarray,
             plan: np.ndarray, waypoint: np.ndarray, sdf: np.ndarray | None = None,
             unguided: np.ndarray | None = None, events: dict[str, str] | None = None) -> None:
        """What the UAV saw and decided at step ``k``, ``distance`` m into the trial: ``pose``
        [x, y, z, yaw], ``points`` (N, 3), ``plan`` and ``unguided`` (H, 4), ``waypoint`` (4,), all
        world frame; ``image`` (H, W) uint8; ``sdf`` (nx, ny) metres; ``events``: ``{kind: text}``
        logged under ``events/<kind>``."""
        rr, rec = self.rr, self.rec
        self._time(k, distance)
        p = np.asarray(pose, float)
        self.track.append(p[:3])
        finite = np.isfinite(points).all(axis=1)
        rec.log("world/os2", rr.Points3D(np.asarray(points, np.float32)[finite], radii=0.03, colors=[30, 140, 230]))
        rec.log("world/uav", rr.Points3D([p[:3]], radii=0.15, colors=[240, 120, 20]),
                rr.Arrows3D(origins=[p[:3]], vectors=[[0.6 * np.cos(p[3]), 0.6 * np.sin(p[3]), 0.0]],
                            colors=[240, 120, 20]))
        rec.log("world/trajectory", rr.LineStrips3D([np.asarray(self.track)], colors=[240, 120, 20]))
        path = np.vstack([p[None, :3], np.asarray(plan, float)[:, :3]])
        rec.log("world/plan", rr.LineStrips3D([path], colors=[40, 200, 90]),
                rr.Points3D(path[1:], radii=0.06, colors=[40, 200, 90]))
        if unguided is not None and np.abs(np.asarray(unguided)[:, :3] - plan[:, :3]).max() > GUIDED_M:
            rec.log("world/plan_unguided", rr.LineStrips3D([np.vstack([p[None, :3], unguided[:, :3]])],
                                                           colors=[200, 60, 200]))
        else:
            rec.log("world/plan_unguided", rr.Clear(recursive=False))
        rec.log("world/waypoint", rr.Points3D([np.asarray(waypoint, float)[:3]], radii=0.1, colors=[250, 220, 30]))
        rec.log("camera/image", rr.Image(np.asarray(image, np.uint8)))
        if sdf is not None:
            rec.log("sdf/slice", rr.Image(sdf_image(sdf)))
        for kind, text in (events or {}).items():
            rec.log(f"events/{kind}", rr.TextLog(f"step {k}: {text}", level="WARN"))

    def coverage(self, k: int, distance: float, coverage: float) -> None:
        """Coverage (%) after step ``k``, at the distance flown after it (the protocol's curve)."""
        self._time(k, distance)
        self.rec.log("metrics/coverage", self.rr.Scalars(float(coverage)))

    def _time(self, k: int, distance: float) -> None:
        self.rec.set_time("step", sequence=int(k))
        self.rec.set_time("distance_cm", sequence=int(round(100 * float(distance))))

    def close(self) -> Path:
        self.rec.flush()
        self.rec.disconnect()
        return self.path


def read_recording(path: str | Path, index: str = "step"):
    """A recording's rows on timeline ``index`` as a pyarrow table (one column per entity and
    component, e.g. ``/world/os2:Points3D:positions``), through Rerun's dataframe API: a catalog
    server on 127.0.0.1 only, for the duration of the call (``rerun-sdk[catalog]``, in ``[viz]``)."""
    rr = _rerun()
    with rr.server.Server(host="127.0.0.1", datasets={"trial": [str(path)]}, temporary=True) as server:
        client = server.client()  # held: the query runs through it
        dataset = client.get_dataset("trial")
        return dataset.reader(index=index).to_arrow_table()


def points_world(points: np.ndarray, pose7: np.ndarray, mount, odom) -> np.ndarray:
    """OS-2 points (N, 3), sensor frame -> world frame, through the odometry pose (7,) and the
    odometry frame ``odom`` (:class:`caveat.sim.env.OdometryFrame`)."""
    from caveat.inference.sdf import scan_points_odom

    p = scan_points_odom(points, pose7, mount)
    return p @ rot_z(odom.yaw0).T + odom.origin


def plan_world(plan: np.ndarray, odom) -> np.ndarray:
    """A plan (H, 4) in the odometry frame -> world frame."""
    out = []
    for w in np.asarray(plan, float):
        p, yaw = odom.to_world(w[:3], w[3])
        out.append([*p, yaw])
    return np.asarray(out)


def scene_mesh(scene) -> tuple[np.ndarray, np.ndarray]:
    """The scene's solids as triangles, without the ceiling, which would hide the rooms from the 3-D
    view's eye above them (a mesh family's ceiling is part of its mesh and stays)."""
    open_top = dataclasses.replace(scene, boxes=[b for b in scene.boxes if b.kind != "ceiling"])
    m = open_top.to_trimesh(sections=32)
    return np.asarray(m.vertices), np.asarray(m.faces)


class EvalRecorder:
    """``python -m caveat.eval ... record=rerun``: a trial as ``<record_dir>/trial_<i>.rrd``."""

    def __init__(self, cfg, index: int, seed: int, env, planner) -> None:
        from omegaconf import OmegaConf

        self.cfg, self.env = cfg, env
        inner = getattr(planner, "planner", None)  # the learned planner's RecedingHorizonPlanner
        if inner is not None:
            inner.keep_unguided = bool(cfg.inference.guidance.enabled)
        self.inner = inner
        folder = Path(cfg.record_dir or Path(cfg.out_dir or ".") / "rerun" / cfg.planner)
        meta = {"trial": index, "seed": seed, "planner": cfg.planner, "env": cfg.env.family,
                "scene_seed": env.scene.seed, "checkpoint": cfg.checkpoint,
                "inference": OmegaConf.to_container(OmegaConf.structured(cfg.inference))}
        self.rec = TrialRecording(folder / f"trial_{index:03d}.rrd", meta, scene_mesh(env.scene),
                                  key="record_dir" if cfg.record_dir else "out_dir")

    def step(self, k: int, obs: dict, plan: np.ndarray | None, action: np.ndarray, replaced: bool,
             distance: float) -> None:
        from caveat.inference.sdf import local_sdf

        env, c = self.env, self.cfg
        mount = np.asarray(c.sensors.os2.mount, float)
        s = env.world.state
        plan = np.asarray(action, float)[None] if plan is None else np.asarray(plan, float)
        unguided = None
        if self.inner is not None and self.inner.last_unguided is not None:
            unguided = plan_world(self.inner.last_unguided, env.odom)
        sdf = local_sdf(np.asarray(obs["points"], float), np.asarray(obs["pose"], float), mount,
                        c.inference.guidance).values
        self.rec.step(k, distance, np.r_[s.pos, s.yaw], points_world(obs["points"], obs["pose"], mount, env.odom),
                      obs["image"], plan_world(plan, env.odom), plan_world(np.asarray(action)[None], env.odom)[0],
                      sdf=sdf, unguided=unguided,
                      events={"fallback": "the plan's first waypoint would collide; the fallback flew a neighbouring "
                              "motion"} if replaced else None)

    def after(self, k: int, info: dict) -> None:
        """Coverage after step ``k`` (the environment's ``info`` once the step is flown)."""
        self.rec.coverage(k, info["distance"], info["coverage"])

    def close(self) -> None:
        self.rec.close()


def record_demo(path: str | Path, episode: int, out: str | Path | None = None) -> Path:
    """One demonstration of a demo file as an ``.rrd`` (``python -m caveat.viz``): its scene is
    regenerated from the file's family and the episode's scene seed."""
    from omegaconf import OmegaConf

    from caveat.data.format import check_file, demo_names, read_episode
    from caveat.inference.configuration import GuidanceConfig
    from caveat.inference.sdf import local_sdf
    from caveat.sim.env import OdometryFrame
    from caveat.sim.registry import make_scene

    out = Path(out or Path(path).with_name(f"{Path(path).stem}_episode{episode}.rrd"))
    if out.resolve() == Path(path).resolve():
        raise ConfigError(f"--out {out} is the demo file itself: the recording would replace it; choose another "
                          "path (default: beside the demo file, <name>_episode<i>.rrd)")
    check_writable(out)
    attrs = check_file(path)
    names = demo_names(path)
    name = f"demo_{episode}"
    if name not in names:
        raise ConfigError(f"{path} has no episode {episode}; it holds {', '.join(names[:8])}"
                          + (" ..." if len(names) > 8 else ""))
    ep = read_episode(path, name)
    cfg = OmegaConf.to_container(OmegaConf.create(str(attrs.get("config") or "{}"))) or {}
    family = str(attrs.get("env_family"))
    if family == "mesh":
        raise ConfigError(f"{path}: mesh demonstrations are not regenerated for viewing (their mesh file is "
                          "not stored); record an evaluation trial with record=rerun instead")
    scene = make_scene(family, int(ep.attrs["scene_seed"]))
    sx, sy, _, syaw = np.asarray(ep.attrs["start_pose"], float)
    odom = OdometryFrame(np.array([sx, sy, scene.floor_z]), syaw)
    mount = np.asarray(((cfg.get("sensors") or {}).get("os2") or {}).get("mount", [0.0, 0.0, 0.12]), float)
    guidance = GuidanceConfig()
    meta = {"file": str(path), "episode": episode, "env": family, "scene_seed": int(ep.attrs["scene_seed"]),
            "steps": ep.num_samples, "coverage": float(ep.coverage[-1]) if ep.num_samples else 0.0}
    rec = TrialRecording(out, meta, scene_mesh(scene), key="--out")
    h = 8
    for k in range(ep.num_samples):
        pose7 = ep.pose[k].astype(float)
        pw, yaw = odom.to_world(pose7[:3], _yaw(pose7))
        plan = ep.plans[k] if ep.plans is not None else ep.actions[k:k + h]
        rec.step(k, float(ep.distance[k - 1]) if k else 0.0, np.r_[pw, yaw],
                 points_world(ep.points[k], pose7, mount, odom), ep.image[k], plan_world(plan, odom),
                 plan_world(ep.executed[k][None], odom)[0],
                 sdf=local_sdf(ep.points[k].astype(float), pose7, mount, guidance).values,
                 events={"perturbed": "noise injection moved the executed waypoint off the label"}
                 if ep.source[k] == 1 else None)
        rec.coverage(k, float(ep.distance[k]), float(ep.coverage[k]))
    return rec.close()


def _yaw(pose7: np.ndarray) -> float:
    from caveat.geometry.transforms import quat_to_yaw

    return float(quat_to_yaw(pose7[3:7]))
