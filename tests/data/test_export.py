"""Demo files for other tools: robomimic reads format version 2 as it is; the LeRobot v3.0 export."""

import io
import json

import h5py
import numpy as np
import pytest

from caveat.data.dataset import list_episodes, split_episodes
from caveat.data.export import main, to_lerobot, to_robomimic
from caveat.data.format import FORMAT_VERSION, check_file, read_episodes
from caveat.errors import ConfigError
from tests.train.fixtures import write_synthetic

LENGTHS = (20, 14, 11, 9)


def _v1(path):
    """Turn a demo file into what version 1 wrote: no rewards, dones, env_args or mask."""
    with h5py.File(path, "a") as f:
        f["data"].attrs["format_version"] = 1
        del f["data"].attrs["env_args"], f["mask"]
        for g in f["data"].values():
            del g["rewards"], g["dones"]
    return path


def test_demo_files_carry_what_robomimic_reads(tmp_path):
    path = write_synthetic(tmp_path / "d.h5", lengths=LENGTHS)
    eps = read_episodes(path)
    with h5py.File(path, "r") as f:
        assert f["data"].attrs["format_version"] == FORMAT_VERSION == 2
        env = json.loads(f["data"].attrs["env_args"])
        assert env == {"env_name": "caveat/Explore-v0", "type": 2, "env_kwargs": {"family": "synthetic"}}
        for i, ep in eps.items():
            g = f[f"data/demo_{i}"]
            np.testing.assert_allclose(np.cumsum(g["rewards"][()]), ep.coverage, atol=1e-4)  # gains sum to coverage
            assert g["dones"][()].tolist() == [0] * (len(ep.actions) - 1) + [1]
        train = [n.decode() for n in f["mask/train"][()]]
        valid = [n.decode() for n in f["mask/valid"][()]]
    # the mask is training's own trajectory split of the file (2 %, seed 42: one of four held out)
    tr, va = split_episodes(list_episodes([str(path)]), 0.02, 42)
    assert train == [e.name for e in tr] and valid == [e.name for e in va] and len(valid) == 1
    assert sorted(train + valid) == sorted(f"demo_{i}" for i in eps)


def test_robomimic_sequence_dataset_opens_a_demo_file(tmp_path):
    pytest.importorskip("robomimic.utils.dataset")  # make test installs it (--no-deps: it would pull CUDA torch)
    import robomimic.utils.obs_utils as obs_utils
    from robomimic.utils.dataset import SequenceDataset

    path = write_synthetic(tmp_path / "d.h5", lengths=LENGTHS)
    eps = read_episodes(path)
    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": ["pose"], "rgb": []}})
    ds = SequenceDataset(str(path), obs_keys=("pose",), dataset_keys=("actions", "rewards", "dones"),
                         load_next_obs=False, filter_by_attribute="train", hdf5_cache_mode="low_dim",
                         hdf5_use_swmr=False, seq_length=4, pad_seq_length=True)
    with h5py.File(path, "r") as f:
        train = [int(n.decode().split("_")[1]) for n in f["mask/train"][()]]
    assert len(ds) == sum(len(eps[i].actions) for i in train)
    item = ds[0]  # the first training demo's first 4 steps
    ep = eps[train[0]]
    np.testing.assert_allclose(item["actions"], ep.actions[:4], atol=1e-6)
    np.testing.assert_allclose(item["obs"]["pose"], ep.pose[:4], atol=1e-6)
    np.testing.assert_allclose(item["rewards"], np.diff(ep.coverage[:4], prepend=0), atol=1e-4)


def test_version_1_files_still_read_and_upgrade(tmp_path, capsys):
    path = _v1(write_synthetic(tmp_path / "old.h5", lengths=LENGTHS))
    assert check_file(path)["format_version"] == 1
    old = read_episodes(path)
    assert main(["robomimic", str(path), str(tmp_path / "new.h5")]) == 0
    new = read_episodes(tmp_path / "new.h5")
    assert sorted(old) == sorted(new)
    for i in old:
        for k in ("points", "image", "pose", "actions", "coverage", "executed", "source"):
            np.testing.assert_array_equal(getattr(old[i], k), getattr(new[i], k))
    with h5py.File(tmp_path / "new.h5", "r") as f:
        assert f["data"].attrs["format_version"] == 2 and "mask/train" in f and "rewards" in f["data/demo_0"]
        assert json.loads(f["data"].attrs["env_args"])["env_name"] == "caveat/Explore-v0"
    with pytest.raises(ConfigError, match="replace its source"):
        to_robomimic(path, path)


def test_lerobot_export_follows_the_v3_schema_and_keeps_every_value(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    pd = pytest.importorskip("pandas")
    from PIL import Image

    a = write_synthetic(tmp_path / "a.h5", lengths=(20, 14))
    b = write_synthetic(tmp_path / "b.h5", lengths=(9,), seed=7)
    with h5py.File(b, "a") as f:
        f["data"].attrs["env_family"] = "other"
    out = tmp_path / "lr"
    to_lerobot([str(a), str(b)], out, file_mb=0.01)  # a small file limit: one data file per episode here
    assert len(list((out / "data").rglob("*.parquet"))) == 3
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 1.0
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, 43, 2)
    assert info["splits"] == {"train": "0:3"}
    feats = info["features"]
    for k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert feats[k]["shape"] == [1]
    assert feats["observation.images.camera"] == {"dtype": "image", "shape": [24, 32, 1],
                                                  "names": ["height", "width", "channels"]}
    assert feats["observation.points"]["shape"] == [64, 3] and feats["action"]["shape"] == [4]

    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    assert tasks.index.name == "task" and tasks.loc["explore other", "task_index"] == 1
    sources = [(a, 0), (a, 1), (b, 0)]
    index = 0
    for e, (row, (src, i)) in enumerate(zip(episodes, sources, strict=True)):
        ep = read_episodes(src)[i]
        t = len(ep.actions)
        assert (row["episode_index"], row["length"], row["dataset_from_index"], row["dataset_to_index"]) == \
            (e, t, index, index + t)
        data = pq.read_table(out / info["data_path"].format(chunk_index=row["data/chunk_index"],
                                                            file_index=row["data/file_index"])).to_pydict()
        at = [k for k, ep_i in enumerate(data["episode_index"]) if ep_i == e]
        assert data["index"][at[0]:at[-1] + 1] == list(range(index, index + t)) and len(at) == t
        assert data["frame_index"][at[0]] == 0 and data["timestamp"][at[-1]] == t - 1
        family = "other" if src == b else "synthetic"
        assert row["tasks"] == [f"explore {family}"]
        assert data["task_index"][at[0]] == tasks.loc[f"explore {family}", "task_index"]
        np.testing.assert_array_equal(np.array(data["action"][at[0]:at[-1] + 1], np.float32), ep.actions)
        np.testing.assert_array_equal(np.array(data["observation.points"][at[0]:at[-1] + 1], np.float32), ep.points)
        np.testing.assert_array_equal(np.array(data["observation.state"][at[0]:at[-1] + 1], np.float32), ep.pose)
        png = data["observation.images.camera"][at[-1]]["bytes"]
        np.testing.assert_array_equal(np.array(Image.open(io.BytesIO(png))), ep.image[-1])  # lossless
        assert data["next.done"][at[0]:at[-1] + 1] == [False] * (t - 1) + [True]
        np.testing.assert_allclose(np.cumsum(data["next.reward"][at[0]:at[-1] + 1]), ep.coverage, atol=1e-4)
        index += t
    stats = json.loads((out / "meta/stats.json").read_text())
    acts = np.concatenate([read_episodes(a)[0].actions, read_episodes(a)[1].actions, read_episodes(b)[0].actions])
    np.testing.assert_allclose(stats["action"]["mean"], acts.mean(0), atol=1e-5)
    np.testing.assert_allclose(stats["action"]["std"], acts.std(0), atol=1e-5)
    assert stats["action"]["count"] == [43] and np.shape(stats["observation.images.camera"]["mean"]) == (1, 1, 1)
    with pytest.raises(ConfigError, match="not empty"):
        to_lerobot([str(a)], out)


def test_collection_env_args_recreate_its_environment_through_gymnasium():
    import gymnasium

    import caveat  # noqa: F401  (registers the ids)
    from caveat.config import CollectConfig, compose
    from caveat.expert.collect import robomimic_env_args

    c = compose(CollectConfig, {"env": {"family": "four_rooms", "max_steps": 77},
                                "sensors": {"os2": {"columns": 512}}, "flight": {"v_max": 0.4}})
    args = json.loads(robomimic_env_args(c))
    assert args["env_name"] == "caveat/Explore-v0" and args["type"] == 2
    env = gymnasium.make(args["env_name"], **args["env_kwargs"]).unwrapped
    assert (env.cfg.env.family, env.cfg.env.max_steps) == ("four_rooms", 77)
    assert env.cfg.sensors.os2.columns == 512 and env.cfg.flight.v_max == 0.4
    env.close()


def test_normalized_robomimic_export_passes_robomimics_action_check_and_undoes(tmp_path):
    import subprocess
    import sys

    from caveat.data.export import action_bounds, denormalize_actions

    pytest.importorskip("robomimic")
    path = write_synthetic(tmp_path / "d.h5", lengths=LENGTHS)
    old = read_episodes(path)

    def dataset_info(p):  # robomimic's own script: it reads the file, then enforces actions in [-1, 1]
        return subprocess.run([sys.executable, "-m", "robomimic.scripts.get_dataset_info", "--dataset", str(p)],
                              capture_output=True, text=True, timeout=120)

    raw = dataset_info(path)  # metres: robomimic refuses them
    assert raw.returncode != 0 and "Dataset should have actions in [-1., 1.]" in raw.stderr
    out = tmp_path / "norm.h5"
    assert main(["robomimic", "--normalize-actions", str(path), str(out)]) == 0
    info = dataset_info(out)
    assert info.returncode == 0, info.stderr
    assert f"total trajectories: {len(LENGTHS)}" in info.stdout

    low, high = action_bounds(out)
    acts = np.concatenate([old[i].actions for i in sorted(old)])
    np.testing.assert_allclose(low, acts.min(0))
    np.testing.assert_allclose(high, acts.max(0))
    assert action_bounds(path) is None
    new = read_episodes(out)
    for i in old:
        a = new[i].actions
        assert a.min() >= -1.0 and a.max() <= 1.0
        np.testing.assert_allclose(denormalize_actions(a, low, high), old[i].actions, rtol=0, atol=1e-5)
        for k in ("pose", "executed", "coverage", "points", "image"):  # only the labels are rescaled
            np.testing.assert_array_equal(getattr(new[i], k), getattr(old[i], k))
    with pytest.raises(ConfigError, match="already normalised"):
        to_robomimic(out, tmp_path / "twice.h5", normalize=True)


def test_normalizing_keeps_a_constant_action_dimension_invertible(tmp_path):
    from caveat.data.export import denormalize_actions, normalize_actions

    a = np.array([[0.0, 2.0, -3.0, 1.5], [1.0, 2.0, 3.0, -1.5], [0.5, 2.0, 0.0, 0.0]], np.float32)
    low, high = a.min(0).astype(np.float64), a.max(0).astype(np.float64)
    n = normalize_actions(a, low, high)
    assert n.dtype == np.float32 and n.min() >= -1 and n.max() <= 1
    np.testing.assert_allclose(n[:, 0], [-1, 1, 0], atol=1e-7)
    np.testing.assert_allclose(n[:, 1], -1)
    np.testing.assert_allclose(denormalize_actions(n, low, high), a, atol=1e-6)


def test_lerobot_export_writes_2d_features_and_source_files_as_lerobot_reads_them(tmp_path, monkeypatch):
    pq = pytest.importorskip("pyarrow.parquet")
    pytest.importorskip("pandas")
    from caveat.data.format import Episode, write_file
    from tests.train.fixtures import synthetic_episode

    eps = {}
    for i, t in enumerate((6, 5)):  # with the expert's look-ahead: a second 2-D feature
        e = synthetic_episode(t, i)
        plans = np.random.default_rng(i).normal(size=(t, 8, 4)).astype(np.float32)
        plans[:, 0] = e.actions
        eps[i] = Episode(**{**e.__dict__, "plans": plans})
    (tmp_path / "demos").mkdir()
    write_file(tmp_path / "demos/p.h5", {i: (lambda e=e: e) for i, e in eps.items()},
               {"env_family": "synthetic", "config": ""})
    monkeypatch.chdir(tmp_path)  # relative sources, as a user types them
    to_lerobot(["demos"], "lr")
    info = json.loads((tmp_path / "lr/meta/info.json").read_text())
    schema = pq.read_schema(tmp_path / "lr/data/chunk-000/file-000.parquet")
    hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]  # what datasets.Features.to_dict() writes
    assert set(hf) == set(info["features"])
    assert hf["observation.points"] == {"shape": [64, 3], "dtype": "float32", "_type": "Array2D"}
    assert hf["action.plan"] == {"shape": [8, 4], "dtype": "float32", "_type": "Array2D"}
    assert hf["action"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 4, "_type": "List"}
    assert hf["observation.images.camera"] == {"_type": "Image"}
    assert hf["next.done"] == {"dtype": "bool", "_type": "Value"}
    assert hf["index"] == {"dtype": "int64", "_type": "Value"}
    for k, shape in (("observation.points", [64, 3]), ("action.plan", [8, 4])):
        field = schema.field(k)  # datasets' Array2D storage: nested lists, tagged with its extension type
        assert str(field.type) == "list<element: list<element: float>>"
        assert field.metadata[b"ARROW:extension:name"] == b"datasets.features.features.Array2DExtensionType"
        assert json.loads(field.metadata[b"ARROW:extension:metadata"]) == [shape, "float32"]
    assert str(schema.field("action").type) == "fixed_size_list<element: float>[4]"
    data = pq.read_table(tmp_path / "lr/data/chunk-000/file-000.parquet").to_pydict()
    np.testing.assert_array_equal(np.array(data["action.plan"], np.float32),
                                  np.concatenate([eps[0].plans, eps[1].plans]))
    np.testing.assert_array_equal(np.array(data["observation.points"], np.float32),
                                  np.concatenate([eps[0].points, eps[1].points]))
    episodes = pq.read_table(tmp_path / "lr/meta/episodes/chunk-000/file-000.parquet").to_pylist()
    src = str((tmp_path / "demos/p.h5").resolve())  # the demo file each episode came from, from anywhere
    assert [(r["source_file"], r["source_demo"]) for r in episodes] == [(src, "demo_0"), (src, "demo_1")]
    assert info["caveat"]["sources"] == [src]


def test_check_lerobot_export_says_so_without_lerobot(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "scripts/check_lerobot_export.py"
    r = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and r.stdout.count("\n") == 1 and r.stdout.startswith("FAIL: ")
