import numpy as np
import pytest

from caveat.data.dataset import SegmentDataset, find_demo_files, list_episodes, split_episodes
from caveat.data.format import DemoFormatError, read_episodes
from tests.train.fixtures import write_synthetic


def test_windows_padding_and_episode_boundaries(tmp_path):
    path = write_synthetic(tmp_path / "d.h5", lengths=(20, 7))
    eps = list_episodes([str(path)])
    ds = SegmentDataset(eps, window=33, horizon=8, k=4)
    assert ds.num_windows == 20 - 8 + 1 + 0  # the 7-step episode is shorter than a plan
    assert [c for c in ds.chunks] == [(0, 0), (0, 4), (0, 8), (0, 12)]
    ref = read_episodes(path)[0]
    first = ds[0]
    assert first["points"].shape[0] == 33 - 1 + 4
    # window 0 ends at t = 0: 32 padded steps, then the first observation
    assert not first["obs_valid"][:32].any() and first["obs_valid"][32:].all()
    np.testing.assert_array_equal(first["image"][32], ref.image[0])
    assert (first["points"][:32] == 0).all()
    np.testing.assert_array_equal(first["actions"][2], ref.actions[2:10])
    last = ds[3]  # windows ending at t = 12..15: only t = 12 has eight commands left
    assert last["window_valid"].tolist() == [True, False, False, False]
    np.testing.assert_array_equal(last["actions"][0], ref.actions[12:20])
    # its observations are steps -20 .. 15: the first 20 are padding, all of 0 .. 15 exist
    assert last["obs_valid"].tolist() == [False] * 20 + [True] * 16


def test_split_is_by_trajectory_and_seeded(tmp_path):
    a = write_synthetic(tmp_path / "a.h5", lengths=(12,) * 30, seed=0)
    b = write_synthetic(tmp_path / "b.h5", lengths=(12,) * 20, seed=100)
    eps = list_episodes(find_demo_files([str(tmp_path)]))
    assert len(eps) == 50
    train, val = split_episodes(eps, 0.02, 42)
    assert len(val) == 1 and len(train) == 49 and not set(train) & set(val)
    assert split_episodes(eps, 0.02, 42) == (train, val)
    assert split_episodes(eps, 0.02, 7)[1] != val or len(eps) == 1
    assert {e.file for e in eps} == {str(a), str(b)}


def test_missing_or_wrong_files_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no demo files"):
        find_demo_files([str(tmp_path)])
    with pytest.raises(FileNotFoundError):
        find_demo_files([str(tmp_path / "nope.h5")])
    import h5py

    bad = tmp_path / "bad.h5"
    write_synthetic(bad, lengths=(10,))
    with h5py.File(bad, "a") as f:
        del f["data/demo_0/obs/pose"]
        f["data/demo_0/obs"].create_dataset("pose", data=np.zeros((9, 7)))
    with pytest.raises(DemoFormatError, match="lengths differ"):
        list_episodes([str(bad)])
