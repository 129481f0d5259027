"""scripts/frontier_census.py and scripts/coverage_gaps.py (docs/studies/surface-frontiers.md): the census
labels frontier cells against the true geometry and scores the map rules; the gap report reads what a
trial left unobserved against the expert's map."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from caveat.config import ExpertConfig, ForwardLidarConfig
from caveat.expert.frontiers import FrontierManager
from caveat.expert.map import ExplorationMap
from caveat.geometry.occupancy import FREE

ROOT = Path(__file__).resolve().parents[2]


def script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / f"scripts/{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Wall:
    """A solid filling x >= 3 m: the clearance is negative inside it."""

    @staticmethod
    def clearance(points, reach):
        return np.minimum(3.0 - np.asarray(points)[:, 0], reach)


def test_the_census_calls_cells_backed_by_a_solid_and_the_tsdf_rule_drops_those_behind_a_return():
    census = script("frontier_census")
    cfg = ExpertConfig()
    m = ExplorationMap(np.zeros(3), np.array([6.0, 4.0, 2.6]), 0.0, cfg)
    m.state[:30] = FREE  # free up to the wall's face at x = 3 m; the wall's inside is unknown
    m.state[:30, 35:] = 0  # and an unknown room beyond x = 0-3 m, y >= 3.5 m: open frontier cells face it
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    box = m.integrate(np.array([2.95, 1.05, 1.05]), np.array([[3.02, 2.05, 1.05]]), np.array([True]))
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    census.shadow[m] = {d: np.zeros(m.state.shape, bool) for d in census.SHADOWS}
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    assert box is not None and fm.active
    solid, keep = census.census(SimpleNamespace(map=m, frontiers=fm), Wall())
    cells = np.concatenate([c.cells for c in fm.active])
    at = {tuple(c): i for i, c in enumerate(cells)}
    assert solid.any() and (~solid).any()
    face = (cells[:, 0] == 29) & (cells[:, 1] < 34)
    assert face.any() and solid[face].all()  # the face's cells back onto the wall only
    assert not solid[cells[:, 1] == 34].any()  # the row before the unknown room is open
    assert keep["none"].all()
    behind = [at[k] for k in ((29, 21, 10), (29, 22, 10)) if k in at]  # in front of the voxels past the return
    assert behind and not keep["tsdf"][behind].any() and keep["tsdf"][~solid].all()


def test_the_gap_report_reads_a_finished_trial_against_the_experts_map(capsys, monkeypatch):
    gaps = script("coverage_gaps")
    monkeypatch.setattr("sys.argv", ["coverage_gaps.py", "two_rooms", "env.max_steps=8", "max_steps=8",
                                     "sensors.os2.columns=256", "sensors.camera.enabled=false"])
    gaps.main()
    out = capsys.readouterr().out
    assert "trial ended: step_cap" in out and "unobserved" in out and "in the expert's map" in out
    unobserved = int(out.split("unobserved ")[1].split()[0])
    assert unobserved > 0 and "pieces; the largest" in out
