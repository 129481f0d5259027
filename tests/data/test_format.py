import h5py
import numpy as np
import pytest

from caveat.data.format import DemoFormatError, Episode, check_file, read_episodes, write_file
from caveat.data.stats import dataset_stats, format_table


def episode(t=5, n=16, seed=0, family="two_rooms"):
    rng = np.random.default_rng(seed)
    return Episode(points=rng.normal(size=(t, n, 3)).astype(np.float32),
                   image=rng.integers(0, 255, (t, 10, 16), dtype=np.uint8),
                   pose=rng.normal(size=(t, 7)).astype(np.float32), actions=rng.normal(size=(t, 4)).astype(np.float32),
                   coverage=np.linspace(0, 50, t).astype(np.float32), distance=np.linspace(0, 3, t).astype(np.float32),
                   attrs={"episode": seed, "env_family": family})


def test_round_trip_and_determinism(tmp_path):
    eps = {i: episode(t=3 + i, seed=i) for i in range(3)}
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for p in (a, b):
        write_file(p, {i: (lambda e=e: e) for i, e in eps.items()}, {"env_family": "two_rooms", "config": "x: 1"})
    assert a.read_bytes() == b.read_bytes()  # no timestamps: the same episodes give the same bytes
    back = read_episodes(a)
    assert sorted(back) == [0, 1, 2]
    np.testing.assert_array_equal(back[2].points, eps[2].points)
    np.testing.assert_array_equal(back[1].image, eps[1].image)
    attrs = check_file(a)
    assert attrs["total"] == 3 + 4 + 5 and attrs["env_family"] == "two_rooms"


def test_bad_files_get_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        check_file(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    with pytest.raises(DemoFormatError, match="not an HDF5 file"):
        check_file(junk)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=[1, 2])
    with pytest.raises(DemoFormatError, match="not a caveat demo file"):
        check_file(foreign)
    good = tmp_path / "good.h5"
    write_file(good, {0: lambda: episode()}, {"env_family": "two_rooms", "config": ""})
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    with pytest.raises((DemoFormatError, OSError)):
        read_episodes(truncated)
    with h5py.File(good, "a") as f:
        del f["data/demo_0/actions"]
    with pytest.raises(DemoFormatError, match="missing"):
        read_episodes(good)
    bad = episode()
    bad.points[0, 0, 0] = np.nan
    with pytest.raises(DemoFormatError, match="NaN"):
        bad.validate()


def test_stats_table(tmp_path):
    p1, p2 = tmp_path / "a.h5", tmp_path / "b.h5"
    write_file(p1, {0: lambda: episode(t=4), 1: lambda: episode(t=10, seed=1)}, {"env_family": "two_rooms"})
    write_file(p2, {0: lambda: episode(t=7, family="four_rooms")}, {"env_family": "four_rooms"})
    st = dataset_stats([str(p1), str(p2)])
    assert st["trajectories"] == {"four_rooms": 1, "two_rooms": 2}
    assert st["total_steps"] == 21 and st["steps"]["median"] == 7 and st["steps"]["min"] == 4
    assert st["steps"]["std"] == pytest.approx(np.std([4, 10, 7], ddof=1))
    text = format_table(st)
    assert "Median" in text and "four_rooms" in text and "21 recorded time steps" in text
