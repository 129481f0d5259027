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
    """Whole trajectories go to one side: train and validation partition the episodes, round(f n) of
    them (at least one) in validation, each list in the episodes' order; the same seed gives the same
    split, other seeds others; no validation at f = 0 or with a single episode."""
    a = write_synthetic(tmp_path / "a.h5", lengths=(12,) * 30, seed=0)
    b = write_synthetic(tmp_path / "b.h5", lengths=(12,) * 20, seed=100)
    eps = list_episodes(find_demo_files([str(tmp_path)]))
    assert len(eps) == 50 and len(set(eps)) == 50
    assert {e.file for e in eps} == {str(a), str(b)}
    for fraction, n_val in ((0.02, 1), (0.3, 15), (0.001, 1)):
        train, val = split_episodes(eps, fraction, 42)
        assert len(val) == n_val and len(train) == 50 - n_val
        assert not set(train) & set(val) and set(train) | set(val) == set(eps)  # a partition of the episodes
        assert train == [e for e in eps if e in train] and val == [e for e in eps if e in val]  # in order
        assert split_episodes(eps, fraction, 42) == (train, val)  # seeded
    vals = {tuple(split_episodes(eps, 0.3, seed)[1]) for seed in range(4)}
    assert len(vals) == 4  # another seed, another split
    assert split_episodes(eps, 0.0, 42) == (eps, [])
    assert split_episodes(eps[:1], 0.5, 42) == (eps[:1], [])  # one episode: nothing to validate on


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


def test_recorded_plans_are_the_targets_and_label_every_step(tmp_path):
    """An episode with ``plans`` (a DAgger round) is labelled by them: the window ending at t targets
    plans[t], not the next eight actions, and every step has a window; other episodes are unchanged."""
    from caveat.data.format import write_file
    from tests.train.fixtures import synthetic_episode

    plain, dagger = synthetic_episode(20, 0), synthetic_episode(10, 1)
    rng = np.random.default_rng(5)
    dagger.plans = rng.normal(0, 1, (10, 8, 4)).astype(np.float32)
    dagger.plans[:, 0] = dagger.actions
    path = tmp_path / "d.h5"
    write_file(path, {0: lambda: plain, 1: lambda: dagger}, {"env_family": "synthetic", "config": ""})
    eps = list_episodes([str(path)])
    assert [e.plan_horizon for e in eps] == [0, 8]
    ds = SegmentDataset(eps, window=33, horizon=8, k=4)
    assert ds.num_windows == (20 - 8 + 1) + 10
    assert ds.chunks[-3:] == [(1, 0), (1, 4), (1, 8)]
    last = ds[len(ds.chunks) - 1]  # windows ending at t = 8, 9 (of 10 steps) exist: they have plans
    assert last["window_valid"].tolist() == [True, True, False, False]
    np.testing.assert_array_equal(last["actions"][:2], dagger.plans[8:10])
    np.testing.assert_array_equal(ds[len(ds.chunks) - 3]["actions"], dagger.plans[0:4])
    np.testing.assert_array_equal(ds[0]["actions"][1], plain.actions[1:9])  # the plain episode: next actions
    plans, poses = ds.all_plans()
    assert plans.shape == (13 + 10, 8, 4) and poses.shape == (23, 7)
    np.testing.assert_array_equal(plans[13:], dagger.plans)
    with pytest.raises(DemoFormatError, match="plans of 8 waypoints; this policy's horizon is 4"):
        SegmentDataset(eps, window=33, horizon=4, k=4)
    dagger.plans[3, 0] += 1.0  # a plan that does not start at the label is refused on write
    with pytest.raises(DemoFormatError, match="first waypoints are the actions"):
        write_file(tmp_path / "bad.h5", {0: lambda: dagger}, {"env_family": "synthetic", "config": ""})


def test_episodes_end_at_their_first_step_of_full_coverage(tmp_path):
    """train.end_at_coverage: an episode ends at the first step whose coverage (after the step) reached
    the threshold, as a collection stopped there would have recorded it; one that never reached it stays
    whole, and no window reads a step past the end."""
    import h5py

    from caveat.data.format import write_file
    from tests.train.fixtures import synthetic_episode

    full = synthetic_episode(30, 0)
    # 99.9375 is exact in float32, so "reached" can be tested at the threshold itself
    full.coverage = np.concatenate([np.linspace(0, 99.8, 20), np.full(10, 99.9375)]).astype(np.float32)
    short = synthetic_episode(12, 1)  # reaches 90 %
    path = tmp_path / "d.h5"
    write_file(path, {0: lambda: full, 1: lambda: short}, {"env_family": "synthetic", "config": ""})
    assert [e.length for e in list_episodes([str(path)])] == [30, 12]
    eps = list_episodes([str(path)], end_at_coverage=99.9)
    assert [e.length for e in eps] == [21, 12]  # steps 0-20: step 20 is the first at 99.94 %
    ds = SegmentDataset(eps[:1], window=33, horizon=8, k=32)  # one segment reaching past the end
    assert ds.num_windows == 21 - 8 + 1
    last = ds[0]
    assert last["window_valid"].sum() == 14 and last["obs_valid"].sum() == 21  # steps 0 .. 20, none after
    np.testing.assert_array_equal(last["actions"][13], full.actions[13:21])
    # the 12-step episode's coverage is linspace(0, 90, 12): 57.3 % at step 7 is the first above 50 %
    assert [e.length for e in list_episodes([str(path)], end_at_coverage=50.0)][1] == 8

    assert [e.length for e in list_episodes([str(path)], end_at_coverage=99.9375)] == [21, 12]  # reached exactly

    # a DAgger episode (recorded plans, one window per step) ends at the same step, its plans with it
    dagger = synthetic_episode(10, 2)
    dagger.plans = np.random.default_rng(5).normal(0, 1, (10, 8, 4)).astype(np.float32)
    dagger.plans[:, 0] = dagger.actions
    dagger.coverage = np.array([10, 40, 70, 99.9375, 100, 100, 100, 100, 100, 100], np.float32)
    dpath = tmp_path / "dagger.h5"
    write_file(dpath, {0: lambda: dagger}, {"env_family": "synthetic", "config": ""})
    [dep] = list_episodes([str(dpath)], end_at_coverage=99.9)
    assert dep.length == 4 and dep.plan_horizon == 8
    dds = SegmentDataset([dep], window=33, horizon=8, k=8)
    assert dds.num_windows == 4
    plans, poses = dds.all_plans()  # what the action normaliser is fitted on: the kept steps only
    assert plans.shape == (4, 8, 4) and poses.shape == (4, 7)
    np.testing.assert_array_equal(plans, dagger.plans[:4])
    del dds

    del ds  # closes the file it opened
    with h5py.File(path, "a") as h:
        del h["data/demo_0/coverage"]
    with pytest.raises(DemoFormatError, match="demo_0 records no coverage"):
        list_episodes([str(path)], end_at_coverage=99.9)


def test_a_bad_end_at_coverage_is_a_clear_error():
    from caveat.config import TrainConfig
    from caveat.errors import ConfigError

    for bad in (0.0, 120.0):
        with pytest.raises(ConfigError, match="train.end_at_coverage must be a coverage in"):
            TrainConfig(end_at_coverage=bad)
