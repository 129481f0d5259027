import dataclasses

import numpy as np
import pytest

from caveat.errors import ConfigError
from caveat.sim.families import CHECK_RADIUS, START_MARGIN, check_space
from caveat.sim.registry import FAMILIES, family_params, make_scene, names
from tests.conftest import BUILDING_FAMILIES, ROOT, TEST_FAMILIES, TRAIN_FAMILIES
from tests.conftest import FAMILIES as ALL


def assert_valid(scene):
    free = check_space(scene)
    _, n = free.components()
    assert n == 1, f"{scene.family} seed {scene.seed}: free space has {n} components"
    start = np.array(scene.start[:3])
    lo, hi = scene.bounds
    assert np.all(start > lo) and np.all(start < hi)
    clearance = scene.clearance(start[None], cap=5.0)[0]
    assert clearance >= CHECK_RADIUS + START_MARGIN
    assert free.component_at(start).any()


@pytest.mark.parametrize("family", ALL + BUILDING_FAMILIES)
def test_family_builds_connected_with_feasible_start(family):
    for seed in range(6):
        assert_valid(make_scene(family, seed))


@pytest.mark.slow
@pytest.mark.parametrize("family", ALL)
def test_family_many_seeds(family):
    for seed in range(6, 60):
        assert_valid(make_scene(family, seed))


@pytest.mark.parametrize("family", ALL + BUILDING_FAMILIES)
def test_family_is_deterministic_and_seed_dependent(family):
    a, b, c = make_scene(family, 4), make_scene(family, 4), make_scene(family, 5)
    assert a.summary() == b.summary()
    for x, y in zip(a.boxes, b.boxes, strict=True):
        assert x == y
    assert a.summary() != c.summary()


@pytest.mark.parametrize("family", ALL + BUILDING_FAMILIES)
def test_family_has_technical_clutter(family):
    kinds = set()
    for seed in range(6):
        s = make_scene(family, seed)
        kinds |= {b.kind for b in s.boxes} | {c.kind for c in s.cylinders}
    assert {"wall", "floor", "ceiling"} <= kinds
    assert len(kinds & {"crate", "column", "pipe", "duct", "tray"}) >= 3


def _ranges(params):
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}


@pytest.mark.parametrize("test_family,train_family", [("complex_topology_test", "complex_topology"),
                                                      ("occluded_long_room_test", "occluded_long_room"),
                                                      ("building_test", "building"),
                                                      ("building_2f_test", "building_2f")])
def test_test_variants_do_not_overlap_training_ranges(test_family, train_family):
    te, tr = _ranges(family_params(test_family)), _ranges(family_params(train_family))
    differing = [k for k in te if te[k] != tr[k]]
    assert len(differing) >= 6
    for k in differing:
        if isinstance(te[k], tuple):  # [lo, hi] ranges (or unions of them) must be disjoint
            for a in _intervals(te[k]):
                for b in _intervals(tr[k]):
                    assert a[1] < b[0] or b[1] < a[0], f"{k}: test {a} overlaps train {b}"


def _rooms(scene):
    """Rooms of a building's ground floor: the free components of its band once every door is closed,
    counted by the free cells of a coarse top-down grid inside walls."""
    from scipy import ndimage

    lo, hi = scene.bounds
    band = scene.span((0.5, 2.0)) if len(scene.storeys) == 1 else (0.5, 2.0)
    res = 0.25
    xs, ys = np.arange(lo[0] + res / 2, hi[0], res), np.arange(lo[1] + res / 2, hi[1], res)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    walls = np.zeros(gx.shape, bool)
    for b in scene.boxes:
        if b.kind == "wall" and b.center[2] - b.half[2] < band[1] and b.center[2] + b.half[2] > band[0]:
            (cx, cy, _), (hx, hy, _) = b.center, b.half
            walls |= (np.abs(gx - cx) <= hx + res) & (np.abs(gy - cy) <= hy + res)
    for o in (o for o in scene.openings if o.z == scene.storeys[0]):  # close the ground floor's doors
        (cx, cy), half = o.center, 0.5 * o.width + res
        along_x = o.axis == "x"
        walls |= (np.abs(gx - cx) <= (half if along_x else 0.3)) & (np.abs(gy - cy) <= (0.3 if along_x else half))
    labels, n = ndimage.label(~walls)
    sizes = np.bincount(labels.ravel())[1:] * res ** 2
    return int((sizes >= 4.0).sum())  # m2: slivers along walls are not rooms


@pytest.mark.parametrize("family", BUILDING_FAMILIES)
def test_building_floors_are_building_sized_with_rooms_corridors_and_doors(family):
    p = family_params(family)
    doors = _intervals(p.door_width)
    for seed in range(3):
        scene = make_scene(family, seed)
        lo, hi = scene.bounds
        assert np.all((hi - lo)[:2] >= 25.0) and np.all((hi - lo)[:2] <= 45.0)
        widths = [o.width for o in scene.openings]
        assert widths and all(any(a - 1e-9 <= w <= b + 1e-9 for a, b in doors) for w in widths)
        assert 8 <= _rooms(scene) <= 45, f"{family} seed {seed}: {_rooms(scene)} rooms"


@pytest.mark.parametrize("family", BUILDING_FAMILIES)
def test_building_room_bands_stay_within_their_range(family):
    """The bands of rooms fill the floor exactly and each stays inside ``room_size`` (the test families'
    ranges must not reach into training's). Mutation caught: widths drawn past the length and scaled
    down (15-53 % of bands below the range)."""
    from caveat.sim.buildings import _bands
    from caveat.sim.families import draw, draw_int

    p = family_params(family)
    lo, hi = p.room_size
    for seed in range(300):
        rng = np.random.default_rng(seed)
        length = draw(rng, p.length)
        widths, corridors = _bands(rng, length, p.room_size, p.corridor_width, draw_int(rng, p.corridors))
        rooms = np.delete(widths, corridors)
        assert widths.sum() == pytest.approx(length)
        assert rooms.min() >= lo - 1e-9 and rooms.max() <= hi + 1e-9, (seed, rooms)
        assert len(corridors) == len(set(corridors)) and all(0 < k < len(widths) - 1 for k in corridors)


@pytest.mark.slow
@pytest.mark.parametrize("family", BUILDING_FAMILIES)
def test_building_families_many_seeds_and_the_sealed_layouts(family):
    seeds = list(range(6, 16)) + (list(range(100, 110)) if family == "building_test" else [])
    for seed in seeds:
        assert_valid(make_scene(family, seed))


def test_unknown_family_or_parameter_is_a_clear_error():
    with pytest.raises(ConfigError, match="unknown scene family 'five_rooms'"):
        make_scene("five_rooms", 0)
    with pytest.raises(ValueError, match="unknown parameter"):
        make_scene("two_rooms", 0, {"lenght": (5, 6)})
    s = make_scene("two_rooms", 0, {"length": [6.0, 6.0]})
    assert s.bounds[1][0] == pytest.approx(6.0)


def test_registry_is_filled_at_import_and_knows_each_role():
    import subprocess
    import sys

    code = "from caveat.sim.registry import FAMILIES; print(sorted(FAMILIES))"  # a fresh interpreter: no warm-up
    listed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert eval(listed) == sorted(FAMILIES)
    assert TRAIN_FAMILIES == ["two_rooms", "four_rooms", "complex_topology", "occluded_long_room"]
    assert TEST_FAMILIES == ["complex_topology_test", "occluded_long_room_test"]
    assert names("servoing") == ["servoing", "servoing_test"] and names("mesh") == ["mesh"]
    scene = make_scene("mesh", 0, {"path": str(ROOT / "assets/meshes/l_building.obj"), "up_axis": "y"})
    assert scene.family == "mesh" and len(scene.meshes) == 1


@pytest.mark.slow
@pytest.mark.parametrize("family", ALL)
def test_family_many_seeds_step_without_nan(family):
    from caveat.config import sim_config
    from caveat.sim.env import CaveatEnv

    env = CaveatEnv(sim_config(env={"family": family}, sensors={"camera": {"enabled": False}, "os2": {"columns": 512}}))
    rng = np.random.default_rng(0)
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        for _ in range(3):
            obs, r, _, _, info = env.step(np.r_[rng.uniform(-1.5, 1.5, 2), 1.2, rng.uniform(-3, 3)])
            assert all(np.isfinite(v).all() for v in obs.values()) and np.isfinite(r)
            assert env.world.clearance >= 0.2 - 1e-9
    env.close()


def _intervals(r):
    return [tuple(x) for x in r] if isinstance(r[0], (tuple, list)) else [tuple(r)]


WIDE = {"two_rooms_wide": ("complex_topology_test", "occluded_long_room_test"),
        "four_rooms_wide": ("complex_topology_test", "occluded_long_room_test"),
        "complex_topology_wide": ("complex_topology_test",),
        "occluded_long_room_wide": ("occluded_long_room_test",),
        "complex_topology_dense": ("complex_topology_test",)}


@pytest.mark.parametrize("wide", list(WIDE))
def test_wide_families_avoid_every_test_range_and_have_panels(wide):
    assert names("wide") == list(WIDE)
    w = _ranges(family_params(wide))
    for test_family in WIDE[wide]:
        te = _ranges(family_params(test_family))
        shared = ("height", "thickness", "door_width")  # what every family has; the rest only within a kind
        own = ("length", "width", "reach", "cell_size", "corridor_width", "cells", "corridors", "partitions")
        for k in shared + (own if wide.startswith(test_family.removesuffix("_test")) else ()):
            if k not in w or k not in te or (test_family, k) == ("occluded_long_room_test", "door_width"):
                continue  # B_test keeps the training door widths: nothing to avoid
            (t0, t1), = _intervals(te[k])
            for a, b in _intervals(w[k]):
                assert b < t0 or t1 < a, f"{wide}.{k}: {(a, b)} overlaps {test_family}'s {(t0, t1)}"
    panels = 0
    for seed in range(3):
        s = make_scene(wide, seed)
        assert_valid(s)
        panels += sum(1 for b in s.boxes if b.kind == "partition" and b.material == "panel"
                      and b.half[2] < 0.5 * s.bounds[1][2])  # free-standing: shorter than the room
    # the dense family varies room and door sizes only: it has no free-standing panels
    assert panels >= 1 if wide != "complex_topology_dense" else panels == 0


def test_draw_from_a_union_of_ranges_never_lands_in_a_gap_and_a_plain_range_draws_once():
    from caveat.sim.families import draw, draw_int

    rng = np.random.default_rng(0)
    xs = np.array([draw(rng, ((0.0, 1.0), (3.0, 6.0))) for _ in range(4000)])
    assert not np.any((xs > 1.0) & (xs < 3.0)) and xs.min() >= 0 and xs.max() <= 6
    assert 0.2 < np.mean(xs <= 1.0) < 0.3  # uniform over the total length: 1 / 4
    ks = [draw_int(rng, ((1, 2), (7, 8))) for _ in range(400)]
    assert set(ks) == {1, 2, 7, 8}
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    draw(a, (0.0, 1.0))
    b.uniform(0.0, 1.0)
    assert a.random() == b.random()  # a plain range consumes exactly one draw, as before unions existed


@pytest.mark.parametrize("family", ["building_2f", "building_2f_test"])
def test_two_storey_buildings_join_their_storeys_through_an_atrium_or_a_stairwell(family):
    from caveat.sim.coverage import CoverageReference

    kinds = set()
    for seed in range(6):
        scene = make_scene(family, seed)
        ground, upper = scene.storeys
        assert ground == 0.0 and upper > 2.5 and scene.bounds[1][2] > upper + 2.5
        free = check_space(scene)
        reach = free.component_at(np.array(scene.start[:3]))
        zc = free.grid.origin[2] + (np.arange(free.grid.shape[2]) + 0.5) * free.grid.voxel
        assert reach[:, :, zc > upper + 0.5].any(), f"{family} seed {seed}: the upper storey is out of reach"
        kinds.add(scene.params["opening"])
    assert kinds == {"atrium", "stairwell"}
    # the coverage reference counts both storeys: about twice the floor of one
    ref = CoverageReference.build(scene, np.array(scene.start[:3]), 0.2, CHECK_RADIUS, (0.5, 2.0))
    one = ref.floor_area([0.0], (0.5, 2.0))
    assert 1.6 * one < ref.floor_area(scene.storeys, (0.5, 2.0)) < 2.2 * one
