import numpy as np
import pytest

from caveat.config import ExpertConfig, ForwardLidarConfig
from caveat.errors import ConfigError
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


def test_a_cluster_with_unknown_only_below_is_viewed_from_above():
    """The stall of building_2f_test layout 0 (docs/studies/vertical-frontiers.md): viewpoints at a
    cluster's own height graze over it and never clear it. With ``vp_lift`` its rings lie ``vp_lift``
    above its top; with the band too low for that, it is dormant; without ``vp_lift``, at its height.
    The last check is of the map, not of ``vp_lift``: beams that end on the cabinet's top inside the
    cells' layer (as from above) turn every cell into surface, and the cluster goes. Mutations caught:
    ``facing`` ignoring the vertical neighbours, ``vp_lift`` ignored, no dormancy under a low band."""
    lift = ExpertConfig(vp_lift=0.5)
    m = cabinet_map(lift)
    fm = FrontierManager(m, lift, ForwardLidarConfig())
    box = (np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    fm.update(box)
    [cl] = fm.clusters.values()
    assert len(cl.cells) == 80 and (cl.cells[:, 2] == 11).all()
    assert fm.facing(cl.cells) == -1
    assert cl.active and np.allclose(cl.viewpoints[:, 2], 1.15 + 0.5)
    # the default (off): the rings at the cluster's height, 1.15 m
    old = FrontierManager(cabinet_map(ExpertConfig()), ExpertConfig(), ForwardLidarConfig())
    old.update(box)
    assert np.allclose(next(iter(old.clusters.values())).viewpoints[:, 2], 1.15)
    # a band that ends below the cluster's top + one voxel leaves no view from above: dormant
    low = ExpertConfig(plan_z=[0.6, 1.3], vp_lift=0.5)
    fl = FrontierManager(cabinet_map(low), low, ForwardLidarConfig())
    fl.update(box)
    assert fl.clusters and not fl.active
    vp = cl.viewpoints[0, :3]
    xs, ys = np.meshgrid(np.linspace(3.12, 4.08, 25), np.linspace(1.62, 2.38, 20))
    ends = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 1.18)], 1)
    fm.update(m.integrate(vp, ends, np.ones(len(ends), bool)))
    assert not fm.clusters  # every cell of the layer now holds a return: surface, not frontier


def test_a_cluster_with_unknown_only_above_keeps_its_rings_at_its_height():
    """``vp_lift`` moves only clusters whose unknown lies below them: one whose unknown lies all above
    (the top of the frontier box over open space) keeps its rings at its own height, clipped to the band,
    as before (the first version lowered them; building_test layout 0 then stalled, flying at 1.34 m,
    the lowered rings' height)."""
    cfg = ExpertConfig(vp_lift=0.5)
    m = ExplorationMap(np.zeros(3), np.array([6.0, 4.0, 2.6]), 0.0, cfg)
    m.state[:] = FREE
    m.state[30:42, 15:25, 15:] = OCCUPIED
    m.state[31:41, 16:24, 15:] = 0  # unknown from z = 1.5 m up: the free layer 1.4-1.5 m is below it
    m._update_blocked(np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
    [cl] = fm.clusters.values()
    assert (cl.cells[:, 2] == 14).all() and m.box_layers[1] >= 15
    assert fm.facing(cl.cells) == 1
    assert np.allclose(cl.viewpoints[:, 2], 1.45)


def test_frontier_cells_that_two_reached_views_did_not_clear_stop_counting():
    """``clear_views``: the cabinet's top layer (unknown only inside the solid below it) is in plain view
    from two reached viewpoints at its height and stays a frontier; after the second view its cells stop
    counting and its cluster goes. Off (0), or with a third view required, it stays. A view from
    behind the UAV's back counts nothing. Mutations caught: views not counted, the count not compared
    with ``clear_views``, the field of view ignored, the clusters not rebuilt."""
    poses = (np.array([2.3, 2.0, 1.15, 0.0]), np.array([2.3, 1.8, 1.15, 0.0]))
    for views, left in ((0, 1), (3, 1), (2, 0)):
        cfg = ExpertConfig(clear_views=views)
        m = cabinet_map(cfg)
        fm = FrontierManager(m, cfg, ForwardLidarConfig())
        fm.update((np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1))
        assert len(fm.clusters) == 1
        fm.spend(np.array([2.3, 2.0, 1.15, np.pi]))  # facing away: the cabinet is behind it
        for pose in poses:
            fm.spend(pose)
        assert len(fm.clusters) == left, views
        if views:
            assert fm.views.max() == 2
    with pytest.raises(ConfigError, match="does not replay expert.clear_views"):
        ExpertConfig(window=33, revive_dormant=False, progress_steps=0, clear_views=2)


def test_facing_keeps_rays_that_run_on_into_an_unknown_face():
    """``facing``: a cell whose only unknown face is -x is reached through that face by a ray from +x (head
    on, or at 45 deg with a 15 deg threshold), not by one along the face, nor from behind, nor at 45 deg
    when 50 deg from grazing is asked."""
    from caveat.geometry.frontier import facing

    faces = np.zeros((1, 6), bool)
    faces[0, 1] = True  # -x
    point = np.zeros((1, 3))
    cands = np.array([[1.0, 0, 0], [0, -1.0, 0], [-1.0, 0, 0], [1.0, -1.0, 0]])
    s15, s50 = np.sin(np.radians(15)), np.sin(np.radians(50))
    assert facing(cands, point, faces, s15)[:, 0].tolist() == [True, False, False, True]
    assert facing(cands, point, faces, s50)[:, 0].tolist() == [True, False, False, False]
    assert not facing(cands, point, np.zeros((1, 6), bool), s15).any()  # no unknown face: nothing to reach


def test_view_incidence_leaves_a_grazed_top_dormant_and_ordinary_frontiers_viewed():
    """``view_incidence`` (docs/studies/vertical-frontiers.md, fourth version): the cabinet's grazed top
    (unknown only inside it, below) is seen from its own height only along its face, so no viewpoint
    counts and the cluster is dormant; lifted rings look down into it and count. Views from its height do
    not count toward ``clear_views`` either. The open side of a half-known room keeps viewpoints.
    Mutations caught: the incidence test skipped, applied to the wrong faces, or not in the view count."""
    box = lambda m: (np.zeros(3, np.int64), np.asarray(m.grid.shape) - 1)  # noqa: E731
    for cfg, active in ((ExpertConfig(view_incidence=15), False), (ExpertConfig(), True),
                        (ExpertConfig(view_incidence=15, vp_lift=0.5), True)):
        m = cabinet_map(cfg)
        fm = FrontierManager(m, cfg, ForwardLidarConfig())
        fm.update(box(m))
        assert len(fm.clusters) == 1 and bool(fm.active) == active, cfg
    cfg = ExpertConfig(view_incidence=15, clear_views=2)
    m = cabinet_map(cfg)
    fm = FrontierManager(m, cfg, ForwardLidarConfig())
    fm.update(box(m))
    for pose in (np.array([2.3, 2.0, 1.15, 0.0]), np.array([2.3, 1.8, 1.15, 0.0])):
        fm.spend(pose)  # in plain view, but along the top: no view counts
    assert len(fm.clusters) == 1 and fm.views.max() == 0
    for cfg in (ExpertConfig(), ExpertConfig(view_incidence=15)):
        m = known_map(cfg)
        fm = FrontierManager(m, cfg, ForwardLidarConfig())
        fm.update(box(m))
        assert fm.clusters and all(cl.active for cl in fm.clusters.values())


def test_view_incidence_must_be_an_angle():
    for bad in (-1.0, 90.0):
        with pytest.raises(ConfigError, match="expert.view_incidence must be an angle"):
            ExpertConfig(view_incidence=bad)
