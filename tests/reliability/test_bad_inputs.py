"""The bad-input suite (docs/reliability.md): property-based over what a user hands caveat.

Every input is either accepted, with finite results, or refused with one of the project's error types
(:mod:`caveat.errors`), whose message names the field, key or file at fault. Nothing else may escape:
no ``IndexError``, ``KeyError``, ``ZeroDivisionError``, h5py ``OSError`` or omegaconf error. Seeded
(``derandomize``), so a failure reproduces; the example counts are the ``max_examples`` below.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from omegaconf import OmegaConf

from caveat.config import CollectConfig, DemoConfig, EvalConfig, PlannerConfig, SimConfig, TrainRunConfig, compose
from caveat.data.dataset import SegmentDataset, list_episodes, observation_shapes
from caveat.data.format import read_episodes
from caveat.errors import ActionError, CheckpointError, ConfigError, DemoFormatError, ObservationError
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.models.policy import DiffusionPolicy
from caveat.sim.env import CaveatEnv
from caveat.train.sources import load_policy
from caveat.train.trainer import train
from tests.conftest import examples
from tests.train.fixtures import tiny_model, tiny_run, write_synthetic


def suite(n: int) -> settings:
    """``n`` cases under the ``ci`` profile (the counts docs/reliability.md reports), a quarter under
    ``dev``; seeded, no deadline (tests/conftest.py registers both profiles)."""
    return settings(max_examples=examples(n))
SCHEMAS = (SimConfig, CollectConfig, TrainRunConfig, EvalConfig, DemoConfig)


# -- configuration loaders ---------------------------------------------------------------------------
def leaves(cls, prefix: str = "") -> list[str]:
    """Dotted keys of every leaf field of a config schema."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out += leaves(hints[f.name], f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


FIELDS = sorted({(schema, key) for schema in SCHEMAS for key in leaves(schema)}, key=lambda sk: (sk[0].__name__, sk[1]))
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12), st.sampled_from([0, -1, 1]),
    st.text(max_size=6), st.booleans(), st.none(), st.lists(st.floats(-1e3, 1e3), max_size=7),
    st.dictionaries(st.sampled_from(["a", "x"]), st.integers(-3, 3), max_size=2))


def nested(key: str, value) -> dict:
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def value_at(cfg, key: str):
    """The value at dotted ``key`` of a composed config (dataclasses, with dict-valued fields)."""
    for part in key.split("."):
        cfg = cfg[part] if isinstance(cfg, dict) else getattr(cfg, part)
    return cfg


# optional keys whose None the schema always resolves to a default (its __post_init__, documented beside the
# field: the task's demo and runs folders); env.scene_seed's None stays None except for a mesh (one layout)
NONE_RESOLVES = {"data", "runs_dir"}


def as_composed(value, got):
    """``value`` after omegaconf's documented conversions to the field's type, as ``got`` shows it: a
    number or bool given to a str field is its str(), an int given to a bool field its truth value."""
    if isinstance(got, str) and not isinstance(value, str):
        return str(value)
    if isinstance(got, bool) and isinstance(value, int) and not isinstance(value, bool):
        return bool(value)
    return value


@suite(400)
@given(field=st.sampled_from(FIELDS), value=VALUES)
def test_config_values_are_accepted_or_refused_naming_the_key(field, value):
    schema, key = field
    try:
        cfg = compose(schema, nested(key, value))
    except ConfigError as e:
        event("refused")
        assert key.split(".")[-1] in str(e), (key, value, str(e))
        return
    event("accepted")
    # an accepted value is the one the config holds (not dropped, defaulted or altered on the way)
    got, want = value_at(cfg, key), as_composed(value, value_at(cfg, key))
    if value is None and key in NONE_RESOLVES:  # None asks for the default: one is filled in
        assert got is not None, (key, got)
        return
    assert got == want or (want != want and got != got), (key, value, got)  # NaN is NaN


def test_composed_configs_never_share_state():
    """compose merges into a copy of a schema node it builds once per schema (caveat/config/__init__.py): what one
    call merged in, or what its caller then changed, never reaches the next call."""
    from caveat.config import _schema_node

    def schema() -> dict:
        return OmegaConf.to_container(OmegaConf.structured(EvalConfig))

    fresh = OmegaConf.to_object(OmegaConf.structured(EvalConfig))
    first = compose(EvalConfig, {"seed": 7, "inference": {"steps": 3}, "checkpoints": {"a": "x"}})
    assert (first.seed, first.inference.steps, first.checkpoints) == (7, 3, {"a": "x"})
    assert OmegaConf.to_container(_schema_node(EvalConfig)) == schema()  # the cached node took nothing in
    assert compose(EvalConfig) == fresh
    with pytest.raises(ConfigError, match="seed"):
        compose(EvalConfig, {"seed": "many"})
    assert OmegaConf.to_container(_schema_node(EvalConfig)) == schema()  # nor from a refused merge
    assert compose(EvalConfig) == fresh


# -- the demo reader -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_demo(tmp_path_factory) -> Path:
    return write_synthetic(tmp_path_factory.mktemp("demo") / "good.h5", lengths=(12, 9))


def read_everything(path: Path) -> None:
    """What training does with a demo file: list, shapes, plans, every segment; plus a full read."""
    eps = list_episodes([str(path)])
    observation_shapes(eps)
    ds = SegmentDataset(eps, k=4)
    plans, poses = ds.all_plans()
    assert np.isfinite(plans).all() and np.isfinite(poses).all()
    for i in range(len(ds)):
        item = ds[i]
        assert all(np.isfinite(v).all() for v in item.values() if v.dtype.kind == "f")
    read_episodes(path)


@suite(200)
@given(data=st.data())
def test_damaged_demo_files_are_read_or_refused(good_demo, tmp_path_factory, data):
    raw = bytearray(good_demo.read_bytes())
    kind = data.draw(st.sampled_from(["truncate", "flip", "zero"]))
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    else:
        for at in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=16)):
            raw[at] = 0 if kind == "zero" else data.draw(st.integers(0, 255))
    path = tmp_path_factory.mktemp("bad") / "demo.h5"
    path.write_bytes(bytes(raw))
    try:
        read_everything(path)
    except DemoFormatError as e:
        event(f"{kind}: refused")
        assert str(path) in str(e)
        return
    event(f"{kind}: accepted")


# -- the checkpoint loader --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ckpt")
    demo = write_synthetic(root / "demo.h5")
    run = train(tiny_run([str(demo)], str(root / "runs"), max_steps=3))
    return run / "checkpoints" / "step_00000003.pt"


@pytest.fixture(scope="module")
def clean(checkpoint) -> tuple[bytes, dict]:
    """The checkpoint's bytes and its loaded dict, read once: ``mutate`` copies what it changes."""
    return checkpoint.read_bytes(), torch.load(checkpoint, weights_only=True)


MUTATIONS = ["nan", "inf", "shape", "drop", "dtype", "version", "config", "type"]


def mutate(ckpt: dict, how: str, which: int) -> dict:
    ckpt = {k: v for k, v in ckpt.items() if k != "path"}
    key = "ema" if which % 2 else "model"
    names = sorted(ckpt[key])
    name = names[which % len(names)]
    state = dict(ckpt[key])
    if how in ("nan", "inf") and state[name].is_floating_point():
        t = state[name].clone().reshape(-1)
        t[which % t.numel()] = float(how)
        state[name] = t.reshape(state[name].shape)
    elif how == "shape":
        state[name] = torch.zeros(3, 5)
    elif how == "drop":
        state.pop(name)
    elif how == "dtype":
        state[name] = state[name].to(torch.int8)
    elif how == "version":
        ckpt["format_version"] = which
    elif how == "config":
        ckpt["config"] = {"model": {"unet_dims": "wide"}}
    elif how == "type":
        state = [1, 2, 3]
    ckpt[key] = state
    return ckpt


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
@suite(120)
@given(how=st.sampled_from(MUTATIONS + ["truncate", "flip"]), which=st.integers(0, 10**6), data=st.data())
def test_damaged_checkpoints_load_or_are_refused(clean, tmp_path_factory, how, which, data):
    path = tmp_path_factory.mktemp("bad") / "bad.pt"
    raw = bytearray(clean[0])
    if how == "truncate":
        path.write_bytes(bytes(raw[: which % len(raw)]))
    elif how == "flip":
        for at in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8)):
            raw[at] = data.draw(st.integers(0, 255))
        path.write_bytes(bytes(raw))
    else:
        torch.save(mutate(clean[1], how, which), path)
    try:
        policy = load_policy(path)
    except CheckpointError as e:
        event(f"{how}: refused")
        assert str(path) in str(e), str(e)  # the message names the file
        return
    event(f"{how}: accepted")
    h = torch.zeros(1, policy.cfg.h_dim)
    plan = policy.sample_from_state(h, steps=2, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(plan).all()


# -- the planner's observations ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def planner() -> RecedingHorizonPlanner:
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    policy.checkpoint = {"data": {"image_shape": [24, 32]}}  # as recorded by training (scans: any size)
    return RecedingHorizonPlanner(policy, compose(PlannerConfig, {"steps": 2}))


UNIT_QUATERNIONS = hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).map(
    lambda q: q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-3 else np.array([1.0, 0, 0, 0]))

# what can go wrong with an observation (each drawn case applies up to two of these to a valid one)
OBS_FAULTS = {
    "points NaN": lambda o, v: _set(o, "points", _poke(o["points"], np.nan, v)),
    "points inf": lambda o, v: _set(o, "points", _poke(o["points"], -np.inf, v)),
    "points beyond the world": lambda o, v: _set(o, "points", _poke(o["points"], 3e4 * (1 + v), v)),
    "points (N, 2)": lambda o, v: _set(o, "points", o["points"][:, :2]),
    "points empty": lambda o, v: _set(o, "points", o["points"][:0]),
    "points int16": lambda o, v: _set(o, "points", o["points"].astype(np.int16)),
    "points strings": lambda o, v: _set(o, "points", o["points"].astype(str)),
    "image float": lambda o, v: _set(o, "image", o["image"].astype(np.float32) / 255),
    "image RGB": lambda o, v: _set(o, "image", np.repeat(o["image"][..., None], 3, -1)),
    "image 1-D": lambda o, v: _set(o, "image", o["image"].reshape(-1)),
    "image bool": lambda o, v: _set(o, "image", o["image"] > 127),
    "image other size": lambda o, v: _set(o, "image", o["image"][: 1 + int(v * 22)]),  # 1..23 rows of 24
    "pose short": lambda o, v: _set(o, "pose", o["pose"][: int(v * 6)]),
    "pose zero quaternion": lambda o, v: _set(o, "pose", np.r_[o["pose"][:3], 0, 0, 0, 0]),
    "pose scaled quaternion": lambda o, v: _set(o, "pose", np.r_[o["pose"][:3], o["pose"][3:] * (1.01 + 5 * v)]),
    "pose beyond the world": lambda o, v: _set(o, "pose", np.r_[1e9 * (1 + v), o["pose"][1:]]),
    "pose NaN": lambda o, v: _set(o, "pose", _poke(o["pose"], np.nan, v)),
    "missing points": lambda o, v: {k: x for k, x in o.items() if k != "points"},
    "missing pose": lambda o, v: {k: x for k, x in o.items() if k != "pose"},
    "not a dict": lambda o, v: list(o.values()),
}
ACCEPTED_OBS_FAULTS = ("points int16",)  # integer coordinates are numbers: cast, not refused


def _set(obs: dict, key: str, value) -> dict:
    return {**obs, key: value} if isinstance(obs, dict) and key in obs else obs


def _poke(a: np.ndarray, value, where: float) -> np.ndarray:
    a = np.array(a, dtype=float)
    if a.size:
        a.reshape(-1)[int(where * (a.size - 1))] = value
    return a


@st.composite
def observations(draw):
    """A valid observation (any size of scan, any position within 10 km, any unit quaternion), then up
    to two faults of :data:`OBS_FAULTS`."""
    n = draw(st.integers(1, 80))
    obs = {"points": draw(hnp.arrays(np.float32, (n, 3), elements=st.floats(-60, 60, width=32))),
           "image": draw(hnp.arrays(np.uint8, (24, 32))),
           "pose": np.r_[draw(hnp.arrays(np.float64, 3, elements=st.floats(-1e4, 1e4))), draw(UNIT_QUATERNIONS)]}
    faults = draw(st.lists(st.sampled_from(sorted(OBS_FAULTS)), max_size=2, unique=True))
    # a cast first (casting after a NaN would erase it), then edits, dropped keys, and the list last
    for f in sorted(faults, key=lambda f: (f == "not a dict", f.startswith("missing"), f != "points int16")):
        obs = OBS_FAULTS[f](obs, draw(st.floats(0, 1)))
    return faults, obs


@suite(400)
@given(case=observations())
def test_planner_observations_give_a_finite_plan_or_a_named_error(planner, case):
    faults, obs = case
    try:
        plan = planner.act(obs)
    except ObservationError as e:
        event("refused")
        # a valid observation (or one only cast to integers) must be accepted, not refused
        assert any(f not in ACCEPTED_OBS_FAULTS for f in faults), (faults, str(e))
        named = [k for k in ("points", "image", "pose") if f"'{k}'" in str(e)]
        assert named or "not a dict" in faults, (faults, str(e))  # the message names the field
        assert not faults or any(f.split()[-1] in ("dict",) or f.split()[0] in named or f.startswith("missing")
                                 for f in faults), (faults, str(e))
        return
    event("accepted")
    assert plan.shape == (8, 4) and np.isfinite(plan).all()
    assert all(f in ACCEPTED_OBS_FAULTS for f in faults), faults  # every other fault must be refused


def fixed_observation() -> dict:
    """A valid observation: a seeded scan, the 24 x 32 image the planner's policy was trained on, a
    position and a unit quaternion (yaw 0.6 rad)."""
    rng = np.random.default_rng(0)
    return {"points": rng.uniform(-20, 20, (40, 3)).astype(np.float32),
            "image": rng.integers(0, 256, (24, 32), dtype=np.uint8),
            "pose": np.r_[3.0, -2.0, 1.2, np.cos(0.3), 0.0, 0.0, np.sin(0.3)]}


def test_planner_accepts_a_valid_observation_and_refuses_each_fault_naming_its_field(planner):
    """Both outcomes, deterministically: a fixed valid observation gives a finite plan; each fault of
    :data:`OBS_FAULTS` applied alone to it is refused naming its field (``'points'``, ``'image'``,
    ``'pose'``; a list: "dict"), except those documented as accepted (:data:`ACCEPTED_OBS_FAULTS`).

    Mutation caught: the planner refusing every observation (``_check`` raising first: the valid one is
    refused here and in the property test above)."""
    obs = fixed_observation()
    plan = planner.act(obs)
    assert plan.shape == (8, 4) and np.isfinite(plan).all()
    for fault, apply in OBS_FAULTS.items():
        bad = apply(obs, 0.5)
        if fault in ACCEPTED_OBS_FAULTS:
            plan = planner.act(bad)
            assert plan.shape == (8, 4) and np.isfinite(plan).all(), fault
            continue
        with pytest.raises(ObservationError) as e:
            planner.act(bad)
        field = "dict" if fault == "not a dict" else fault.split()[-1] if fault.startswith("missing") else \
            f"'{fault.split()[0]}'"
        assert field in str(e.value), (fault, str(e.value))
    assert np.isfinite(planner.act(obs)).all()  # the refusals left the planner usable


# -- the environment's actions ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def env():
    e = CaveatEnv(compose(SimConfig, {"env": {"family": "two_rooms", "max_steps": 10**6},
                                      "sensors": {"os2": {"columns": 256, "num_points": 64},
                                                  "camera": {"width": 32, "height": 24}}}))
    e.reset(seed=3)
    yield e
    e.close()


ACTION_FAULTS = {
    "NaN": lambda a, v: _poke(a, np.nan, v),
    "inf": lambda a, v: _poke(a, np.inf, v),
    "far away (1e12 m)": lambda a, v: a * 0 + 1e12 * (1 + v),
    "too short": lambda a, v: a[: int(v * 3)],
    "too long": lambda a, v: np.r_[a, a],
    "2-D": lambda a, v: a[None],
    "strings": lambda a, v: [str(x) for x in a][:3] + ["up"],
    "None": lambda a, v: None,
}
ACCEPTED_ACTION_FAULTS = ("far away (1e12 m)", "2-D")  # clamped to the flight box; a (1, 4) array is one waypoint


@st.composite
def actions(draw):
    """A waypoint within 40 m and any yaw, then up to one fault of :data:`ACTION_FAULTS`."""
    a = draw(hnp.arrays(np.float64, 4, elements=st.floats(-40, 40)))
    faults = draw(st.lists(st.sampled_from(sorted(ACTION_FAULTS)), max_size=1))
    for f in faults:
        a = ACTION_FAULTS[f](a, draw(st.floats(0, 1)))
    return faults, a


@suite(60)
@given(case=actions())
def test_env_actions_step_finitely_or_are_refused(env, case):
    faults, action = case
    try:
        obs, reward, _, _, info = env.step(action)
    except ActionError as e:
        event("refused")
        assert "action" in str(e) and faults and faults[0] not in ACCEPTED_ACTION_FAULTS, (faults, str(e))
        return
    event("accepted")
    assert not faults or faults[0] in ACCEPTED_ACTION_FAULTS, faults
    assert np.isfinite(reward) and 0 <= info["coverage"] <= 100 and np.isfinite(info["distance"])
    assert all(np.isfinite(np.asarray(obs[k], float)).all() for k in ("points", "pose"))
    assert abs(np.linalg.norm(obs["pose"][3:]) - 1) < 1e-5


def test_env_accepts_a_valid_action_and_refuses_each_fault(env):
    """Both outcomes, deterministically: a fixed waypoint steps to a finite observation; each fault of
    :data:`ACTION_FAULTS` applied alone to it is refused with an :class:`ActionError` naming the action,
    except those documented as accepted (:data:`ACCEPTED_ACTION_FAULTS`), which step finitely."""
    action = np.array([0.3, 0.2, 1.2, 0.1])

    def steps_finitely(a) -> None:
        obs, reward, _, _, info = env.step(a)
        assert np.isfinite(reward) and 0 <= info["coverage"] <= 100
        assert all(np.isfinite(np.asarray(obs[k], float)).all() for k in ("points", "pose"))

    steps_finitely(action)
    for fault, apply in ACTION_FAULTS.items():
        bad = apply(action.copy(), 0.5)
        if fault in ACCEPTED_ACTION_FAULTS:
            steps_finitely(bad)
            continue
        with pytest.raises(ActionError, match="action"):
            env.step(bad)
    steps_finitely(action)  # the refusals left the environment usable
