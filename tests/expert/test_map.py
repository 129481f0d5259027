import numpy as np
import pytest
from scipy import ndimage

from caveat.expert.map import dilate_cube


@pytest.mark.parametrize("k", [1, 2, 3])
def test_separable_dilation_equals_scipy_binary_dilation(k):
    rng = np.random.default_rng(k)
    mask = rng.random((23, 17, 11)) < 0.03
    mask[0, 0, 0] = mask[-1, -1, -1] = True  # corners: the border counts as empty in both
    ref = ndimage.binary_dilation(mask, np.ones((2 * k + 1,) * 3, bool))
    out = dilate_cube(mask, k)
    assert out.dtype == bool and out.shape == mask.shape
    np.testing.assert_array_equal(out, ref)
    assert out.sum() > mask.sum()


def test_separable_dilation_of_a_non_contiguous_slice():
    mask = np.zeros((20, 20, 20), bool)
    mask[10, 10, 10] = True
    view = mask[::2, 1:, :]
    np.testing.assert_array_equal(dilate_cube(view, 1), ndimage.binary_dilation(view, np.ones((3, 3, 3), bool)))


def test_dilation_accepts_non_bool_masks():
    mask = np.zeros((9, 8, 7))
    mask[4, 4, 3] = 2.0
    out = dilate_cube(mask, 1)
    assert out.shape == mask.shape and out.sum() == 27


def test_coarse_cell_equals_the_fine_cell_halved():
    from caveat.config import ExpertConfig
    from caveat.expert.explorers import COARSE, MapExplorer
    from caveat.expert.map import ExplorationMap

    m = ExplorationMap(np.array([-3.3, -2.1, 0.0]), np.array([7.7, 5.2, 3.0]), 0.0, ExpertConfig())
    explorer = MapExplorer.__new__(MapExplorer)  # only the map is needed
    explorer.map = m
    points = np.random.default_rng(2).uniform(-6, 10, (5000, 3))  # inside and outside the grid
    points[:10, :2] = m.grid.origin[:2] + np.arange(10)[:, None] * m.grid.voxel  # on voxel edges
    for p in points:
        c = m.cell(p)
        assert explorer.coarse_cell(p) == (int(c[0] // COARSE), int(c[1] // COARSE), 0)  # one storey: one layer
    i, j, layers = explorer.coarse_cells(points)
    assert [tuple(c) for c in zip(i, j, layers, strict=True)] == [explorer.coarse_cell(p) for p in points]


def test_tour_costs_of_two_storeys_go_through_the_stairwell():
    """The cost grid of a two-storey map has a layer per band and one between them, free only where a
    free column joins the bands: the cost from a point to the one above it is the way round through
    the opening. Mutations caught: the planar grid of every band merged (the cost would be ~0), the
    connector's slice one voxel too wide or short (a voxel at its ends), a UAV over solid steps put
    in the blocked lower band (no field)."""
    from caveat.config import ExpertConfig
    from caveat.expert.explorers import COARSE, MapExplorer
    from caveat.expert.map import ExplorationMap

    cfg = ExpertConfig()
    m = ExplorationMap(np.zeros(3), np.array([8.0, 4.0, 8.0]), 0.0, cfg, top_floor_z=3.2)
    explorer = MapExplorer.__new__(MapExplorer)
    explorer.map, explorer.cfg = m, cfg
    z0, z1 = m.plan_layers
    a, b = m.layer(m.band_gap[0]), m.layer(m.band_gap[1])  # the lower band's last layer, the upper's first
    slab = (m.layer(2.6), m.layer(3.0))
    explorer.grid = np.ones(m.grid.shape, bool)
    explorer.grid[:, :, z0:z1 + 1] = False  # both storeys' air is free ...
    explorer.grid[:, :, slab[0]:slab[1] + 1] = True  # ... under and over a slab
    o = m.cell(np.array([7.0, 2.0, 0.0]))
    hole = (slice(o[0] - 4, o[0] + 4), slice(o[1] - 4, o[1] + 4))
    explorer.grid[hole + (slice(slab[0], slab[1] + 1),)] = False
    free = explorer.coarse_free()
    assert free.shape[2] == 3 and free[:, :, 0].all() and free[:, :, 2].all()
    assert 0 < free[:, :, 1].sum() <= (8 // COARSE + 1) ** 2  # between the bands: the opening only (8 x 8 voxels)
    below, above = np.array([1.0, 2.0, 1.2]), np.array([1.0, 2.0, 3.2 + 1.2])
    under_the_slab, on_the_floor_above = np.array([1.0, 2.0, 2.4]), np.array([1.0, 2.0, 3.3])
    assert [explorer.coarse_cell(p)[2] for p in (below, under_the_slab, on_the_floor_above, above)] == [0, 0, 2, 2]
    cost = explorer.field_from(free, below)[explorer.coarse_cell(above)]
    assert 2 * 5.5 + 3.2 < cost < 2 * 6.5 + 3.2 + 0.5  # 6 m to the opening, up 3.2 m, 6 m back
    points = np.random.default_rng(5).uniform([0, 0, 0], [8, 4, 5], (500, 3))
    i, j, layers = explorer.coarse_cells(points)
    assert [tuple(c) for c in zip(i, j, layers, strict=True)] == [explorer.coarse_cell(p) for p in points]
    assert set(layers.tolist()) >= {0, 2}

    # the UAV over the top steps of a flight in the opening (its upper half solid up to 2.75 m; the lower
    # steps leave the other half's columns free)
    steps = explorer.grid.copy()
    steps[o[0]:o[0] + 4, o[1] - 4:o[1] + 4, z0:m.layer(2.75) + 1] = True
    explorer.grid = steps
    on_the_stairs = np.array([7.25, 2.0, 2.9])
    free = explorer.coarse_free()
    assert explorer.coarse_cell(on_the_stairs)[2] in (1, 2)
    field = explorer.field_from(free, on_the_stairs)
    assert np.isfinite(field[explorer.coarse_cell(above)]) and np.isfinite(field[explorer.coarse_cell(below)])
    for end, closes in ((a + 1, True), (b - 1, True), (a, False), (b, False)):  # the connector's own voxels only
        grid = np.ones(m.grid.shape, bool)
        grid[:, :, z0:z1 + 1] = False
        grid[:, :, slab[0]:slab[1] + 1] = True
        grid[hole + (slice(slab[0], slab[1] + 1),)] = False
        grid[hole + (end,)] = True
        explorer.grid = grid
        assert (explorer.coarse_free()[:, :, 1].sum() == 0) == closes, end

    one = ExplorationMap(np.zeros(3), np.array([8.0, 4.0, 8.0]), 0.0, cfg)
    explorer.map = one
    explorer.grid = np.zeros(one.grid.shape, bool)
    assert explorer.coarse_free().shape[2] == 1


def test_the_map_of_a_two_storey_building_spans_both_storeys_bands():
    from caveat.config import ExpertConfig
    from caveat.expert.map import ExplorationMap

    cfg = ExpertConfig()
    lo, hi = np.zeros(3), np.array([4.0, 4.0, 8.0])
    one, two = ExplorationMap(lo, hi, 0.0, cfg), ExplorationMap(lo, hi, 0.0, cfg, top_floor_z=3.2)
    assert one.plan_band == pytest.approx((0.6, 1.8)) and two.plan_band == pytest.approx((0.6, 5.0))
    top = two.grid.origin[2] + two.grid.shape[2] * two.grid.voxel
    assert top >= 3.2 + cfg.box_z[1] + 0.5 - 1e-9 > one.grid.origin[2] + one.grid.shape[2] * one.grid.voxel
    assert two.box_layers[1] == two.layer(3.2 + cfg.box_z[1]) and two.plan_layers[1] == two.layer(5.0)


def test_the_box_sides_are_walls_for_planning():
    """A wall whose face lies exactly on the exploration box's side (a box of whole voxels, as a user sets
    around a building) is outside the map: its returns land in no voxel, and the voxels beside it are
    carved free. The planning grid still keeps the UAV ``inflate`` from every side of the box, and no
    further from anything else. (Before, a viewpoint 0.1 m from such a wall was chosen and flown into:
    2 contacts in a 10.5 m two-storey building, tests/expert/test_expert.py.)
    Mutation caught: the box-side rule of ExplorationMap._update_blocked removed, or either side's term."""
    from caveat.config import ExpertConfig
    from caveat.expert.map import ExplorationMap

    cfg = ExpertConfig()
    m = ExplorationMap(np.zeros(3), np.array([4.0, 4.0, 3.0]), 0.0, cfg)
    assert m.grid.shape[:2] == (40, 40)  # whole voxels: the sides are voxel faces
    t = np.linspace(0.0, 4.0, 400)
    out = 1e-6  # returns just outside the box on every side: in no voxel of the grid
    sides = [np.stack([np.full_like(t, 4.0 + out), t], 1), np.stack([t, np.full_like(t, 4.0 + out)], 1),
             np.stack([np.full_like(t, -out), t], 1), np.stack([t, np.full_like(t, -out)], 1)]
    side = np.concatenate(sides)
    for z in np.arange(0.7, 1.75, 0.05):  # level scans from the middle, a slab of layers
        ends = np.concatenate([side, np.full((len(side), 1), z)], axis=1)
        m.integrate(np.array([2.0, 2.0, z]), ends, np.ones(len(ends), bool))
    k, z = m.k_occ, m.layer(1.2)
    assert k == 2 and not m.hits.any()  # no return inside the box
    for line in (m.blocked[:, 20, z], m.blocked[20, :, z], m.blocked[:, 7, z], m.blocked[33, :, z]):
        assert line[:k].all() and line[-k:].all()  # within inflate of either side: blocked
        assert not line[k:-k].any()  # the rest of the carved line: free for planning
