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
