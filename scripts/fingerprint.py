"""Fingerprint of scenes, starts and a short expert episode per family, to show that a refactor changed
no behaviour: run it before and after, and compare the two JSON files.

    python scripts/fingerprint.py before.json   # ... change the code ...
    python scripts/fingerprint.py after.json && cmp before.json after.json
"""

import hashlib
import json
import sys

import numpy as np
from omegaconf import OmegaConf

from caveat.config import CollectConfig
from caveat.expert import collect as C
from caveat.sim.registry import make_scene, names

SMALL = {"sensors": {"os2": {"columns": 256, "num_points": 64}, "camera": {"width": 32, "height": 24},
                     "forward": {"columns": 48, "rows": 32}}, "episodes": 1, "seed": 3, "progress": False}


def digest(*arrays) -> str:
    m = hashlib.sha256()
    for a in arrays:
        m.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return m.hexdigest()[:16]


def episode(over: dict):
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), SMALL, over))
    return C.regenerate(c, 0)


def main(path: str) -> None:
    out = {}
    for fam in names("train", "test", "servoing"):
        for seed in (0, 1):
            s = make_scene(fam, seed)
            out[f"{fam}/{seed}/scene"] = digest([b.center for b in s.boxes], [b.half for b in s.boxes],
                                                [c.center for c in s.cylinders], s.start, [m.center for m in s.markers])
        servo = fam.startswith("servoing")
        ep = episode({"env": {"family": fam, "max_steps": 6}, "task": "servoing" if servo else "exploration",
                      "expert": {"kind": "servoing" if servo else "fuel"}})
        out[f"{fam}/episode"] = digest(ep.actions, ep.pose, ep.points, ep.image, ep.attrs["start_pose"])
    ep = episode({"env": {"family": "mesh", "max_steps": 6,
                          "mesh": {"path": "assets/meshes/l_building.obj", "up_axis": "y"}}})
    out["mesh/episode"] = digest(ep.actions, ep.pose, ep.points, ep.attrs["start_pose"])
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"{len(out)} entries -> {path}")


if __name__ == "__main__":
    main(sys.argv[1])
