"""Issue 37's narrow doors: the expert passes a 0.8 m door (the narrowest of the test families' and of
`building_test`'s ranges) without contact and explores the room behind it."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from caveat.config import EvalConfig
from caveat.eval.exploration import run_trial
from caveat.sim.registry import load_scene


@pytest.mark.parametrize("layout", [0, 1])
def test_the_expert_passes_a_0_8_m_door_without_contact(layout):
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {
        "env": {"family": "two_rooms", "params": {"door_width": [0.8, 0.8], "doors": [1, 1]}, "scene_seed": layout},
        "planner": "expert", "layouts": 1, "starts": 1,
        "sensors": {"os2": {"columns": 256}, "camera": {"enabled": False}}}))
    scene = load_scene(c, layout)
    (door,) = scene.openings  # one door in the dividing wall, its plane x = door.center[0]
    assert door.width == pytest.approx(0.8) and door.axis == "y"
    t = run_trial(c, 0)
    x = np.asarray(t["poses"])[:, 0]
    wall = door.center[0]
    assert x.min() < wall - 0.5 and x.max() > wall + 0.5  # it flew through, into the other room
    assert t["collisions"] == 0 and t["reason"] == "complete" and t["coverage"][-1] >= 99.0
    assert scene.clearance(np.asarray(t["poses"])[:, :3], 1.0).min() > 0.0
