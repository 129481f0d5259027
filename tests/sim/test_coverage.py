import numpy as np

from caveat.sim.coverage import CoverageReference, CoverageTracker
from caveat.sim.env import CaveatEnv
from caveat.sim.episode import fly_tour
from caveat.sim.scene import Box
from tests.conftest import tiny_room


def test_reference_excludes_solids_and_unreachable_space():
    room = tiny_room(length=6.0, width=4.0, crate=False)
    # a closed 1.2 m box-shaped shed inside the room: its inside is free but unreachable
    t = 0.05
    for c, h in [((4.0, 2.0, 1.25), (0.6, t, 1.25)), ((4.0, 3.2, 1.25), (0.6, t, 1.25)),
                 ((3.4, 2.6, 1.25), (t, 0.6, 1.25)), ((4.6, 2.6, 1.25), (t, 0.6, 1.25))]:
        room.boxes.append(Box((c[0], c[1] - 0.6 if c[1] == 2.0 else c[1] - 0.6, c[2]), h))
    ref = CoverageReference.build(room, np.array([1.0, 1.0, 1.2]), 0.1, 0.2, (0.5, 2.0))
    centers = ref.grid.centers()[ref.mask]
    assert (room.clearance(centers, cap=1.0) > 0).all()
    inside_shed = (np.abs(centers[:, 0] - 4.0) < 0.45) & (np.abs(centers[:, 1] - 2.0) < 0.45)
    assert not inside_shed.any()
    assert (centers[:, 2] > 0.5).all() and (centers[:, 2] < 2.0).all()
    # the cage reaches to within one radius of the walls: the reference does too
    assert centers[:, 0].min() < 0.1 and centers[:, 0].max() > 5.9


def test_coverage_is_monotone_and_complete_on_a_tiny_scene_flown_exhaustively():
    room = tiny_room()
    env = CaveatEnv()
    env.reset(seed=0, options={"scene": room, "start": room.start})
    log = fly_tour(env, 400, spin=True, spacing=0.6, progress=False)
    assert np.all(np.diff(log.coverage) >= 0)
    assert log.coverage[-1] == 100.0
    assert log.collisions == 0
    assert env.coverage.seen == env.coverage.reference.count
    env.close()


def test_tracker_counts_each_voxel_once():
    room = tiny_room(crate=False)
    ref = CoverageReference.build(room, np.array([1.0, 1.2, 1.2]), 0.1, 0.2, (0.5, 2.0))
    tr = CoverageTracker(ref)
    ends = np.array([[2.5, 1.2, 1.2], [1.0, 2.3, 1.3]])
    first = tr.update(np.array([1.0, 1.2, 1.2]), ends)
    assert first > 0 and tr.update(np.array([1.0, 1.2, 1.2]), ends) == 0
    assert 0 < tr.percent < 5
