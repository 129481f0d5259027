import numpy as np

from caveat.config import ExpertConfig, ForwardLidarConfig
from caveat.expert.frontiers import FrontierManager
from caveat.expert.map import ExplorationMap
from caveat.geometry.occupancy import FREE, OCCUPIED


def known_map(cfg):
    """A 6 x 4 m box: the left 3 m known free, the rest unknown; a wall voxel row at x = 1 m."""
    m = ExplorationMap(np.zeros(3), np.array([6.0, 4.0, 2.6]), 0.0, cfg)
    m.state[:30] = FREE
    m.state[10, :15, :] = OCCUPIED
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    return m


def test_clusters_viewpoints_and_splitting():
    cfg = ExpertConfig(cluster_size_xy=1.0)
    m = known_map(cfg)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    assert fm.clusters
    cells = np.concatenate([c.cells for c in fm.clusters.values()])
    assert (cells[:, 0] == 29).all()  # the frontier is the last free layer before the unknown half
    z0, z1 = m.box_layers
    assert cells[:, 2].min() >= z0 and cells[:, 2].max() <= z1
    # the 4 m long frontier face was split into parts no wider than cluster_size_xy from their mean
    for c in fm.clusters.values():
        assert np.linalg.norm(c.down[:, :2] - c.mean[:2], axis=1).max() <= 1.0 + 1e-9
    assert len(fm.clusters) >= 2
    active = fm.active
    assert active
    for c in active:
        v = c.viewpoints
        assert len(v) <= cfg.vp_top and (np.diff(c.coverage) <= 0).all()  # best first
        idx = m.grid.index(v[:, :3])
        assert not m.blocked[tuple(idx.T)].any()  # viewpoints lie in plannable free space
        assert (v[:, 0] < 3.0).all()  # on the known side
        look = np.stack([np.cos(v[:, 3]), np.sin(v[:, 3])], 1)
        assert (np.sum(look * (c.mean[:2] - v[:, :2]), axis=1) > 0).all()  # facing the cluster


def test_small_clusters_are_ignored_and_observation_removes_clusters():
    cfg = ExpertConfig(cluster_min=10_000)
    m = known_map(cfg)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    assert not fm.clusters
    cfg = ExpertConfig()
    m = known_map(cfg)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    box = (np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    fm.update(box)
    assert fm.clusters
    m.state[:] = FREE  # everything observed: no frontier is left
    fm.update(box)
    assert not fm.clusters


def test_a_dormant_cluster_is_revived_once_the_space_in_front_of_it_is_known():
    """A cluster's viewpoints are computed when its cells change, on the map of that moment; revive()
    computes them again on the map as it is (the room in front of a door it is seen through becomes
    known while the frontier cells beyond stay the same). The A_test starts that never left their room
    (trials 8 and 16 of layouts 0-4) ended so: `done` at 9-14 % without it, complete with it
    (docs/expert.md). Mutation caught: revive() skipping dormant clusters."""
    cfg = ExpertConfig()
    m = ExplorationMap(np.zeros(3), np.array([6.0, 4.0, 2.6]), 0.0, cfg)
    m.state[27:30] = FREE  # a thin known slab before the unknown half: no ring point is clear of unknown
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    assert fm.clusters and not fm.active  # dormant: every cluster without a viewpoint
    assert fm.revive() == 0  # the map has not changed: still none
    m.state[:27] = FREE  # the space in front becomes known; the frontier cells (x = 29) stay as they were
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    assert not fm.active  # nothing recomputed them
    assert fm.revive() == len(fm.active) > 0


def cabinet_map(cfg):
    """A 6 x 4 m room known free, with a 1.2 x 1.0 m cabinet: its sides occupied, its solid inside never
    observed (unknown) up to z = 1.1 m, and the voxel layer above it (1.1-1.2 m) carved free by beams that
    skimmed over its top: frontier cells whose only unknown neighbours lie below them."""
    m = ExplorationMap(np.zeros(3), np.array([6.0, 4.0, 2.6]), 0.0, cfg)
    m.state[:] = FREE
    m.state[30:42, 15:25, :11] = OCCUPIED
    m.state[31:41, 16:24, :11] = 0  # UNKNOWN
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    return m


def test_returns_on_a_grazed_top_turn_its_frontier_into_surface():
    """The cabinet's top layer, carved free by beams that skimmed over it, is a frontier whose only
    unknown neighbours lie inside the solid below (the stall of building_2f_test layout 0,
    docs/studies/vertical-frontiers.md); beams that end on the top inside that layer (as from above)
    give every cell a return, and a voxel with a return is surface, not frontier: the cluster goes."""
    cfg = ExpertConfig()
    m = cabinet_map(cfg)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    [cl] = fm.clusters.values()
    assert len(cl.cells) == 80 and (cl.cells[:, 2] == 11).all()
    assert np.allclose(cl.viewpoints[:, 2], 1.15)  # rings at the cluster's own height
    xs, ys = np.meshgrid(np.linspace(3.12, 4.08, 25), np.linspace(1.62, 2.38, 20))
    ends = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 1.18)], 1)
    fm.update(m.integrate(np.array([3.6, 2.0, 1.65]), ends, np.ones(len(ends), bool)))
    assert not fm.clusters  # every cell of the layer now holds a return: surface, not frontier

