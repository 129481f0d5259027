"""Export a policy's networks to ONNX: ``python -m caveat.deploy.export [POLICY] [--out DIR]``
(docs/deployment.md, "ONNX").

POLICY is a shipped policy's name (default ``caveat-small``), a policy folder, a checkpoint or a
training run. DIR (default ``onnx/<name>``) receives ``encoder.onnx``, ``gru.onnx``,
``denoiser.onnx`` and ``manifest.json`` (caveat.inference.onnx); plan with them by
``inference.backend=onnx inference.onnx_dir=DIR``. The export is checked on the spot: the ONNX
planner must reproduce the torch planner's plans on the policy's reference observations within 1e-4.
DIR is checked writable before the export starts, and every file is written whole or not at all.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from caveat.errors import PlanError, user_errors

TOLERANCE = 1e-4  # m (rad): ONNX against torch plans


def check_export(policy_source: str, folder: Path, steps: int = 3) -> float:
    """The largest difference (m, rad) between the torch and the ONNX planner's plans on ``steps``
    seeded reference observations of the policy's training shapes (``reference_observations``: a
    corridor flight), same planner seed."""
    from caveat.inference.configuration import PlannerConfig
    from caveat.inference.pretrained import reference_observations
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from caveat.train.sources import load_policy

    obs = reference_observations(load_policy(policy_source).checkpoint.get("data", {}), steps=steps)
    plans = []
    for backend in ("torch", "onnx"):
        planner = RecedingHorizonPlanner(load_policy(policy_source),
                                         PlannerConfig(backend=backend, onnx_dir=str(folder)))
        plans.append(np.stack([planner.act(o) for o in obs]))
    return float(np.abs(plans[0] - plans[1]).max())


@user_errors
def main(argv: list[str] | None = None) -> None:
    from caveat.common.files import writable_dir
    from caveat.inference.onnx import export_graphs, write_graphs
    from caveat.train.sources import load_policy

    ap = argparse.ArgumentParser(prog="python -m caveat.deploy.export",
                                 description="Export a policy's encoder, GRU and denoiser to ONNX.")
    ap.add_argument("policy", nargs="?", default="caveat-small",
                    help="shipped policy name, policy folder, checkpoint or training run (default caveat-small)")
    ap.add_argument("--out", help="folder to write (default onnx/<name>)")
    a = ap.parse_args(argv)
    out = writable_dir(a.out or Path("onnx") / Path(a.policy).name, "--out")  # before the export's 10-20 s
    t0 = time.perf_counter()
    write_graphs(export_graphs(load_policy(a.policy)), out)  # each file whole or not at all (OutputError)
    size = sum(f.stat().st_size for f in out.iterdir()) / 2**20
    print(f"wrote {out} ({size:.1f} MiB, {time.perf_counter() - t0:.1f} s): "
          f"{', '.join(sorted(f.name for f in out.iterdir()))}")
    diff = check_export(a.policy, out)
    if diff > TOLERANCE:
        raise PlanError(f"the ONNX plans differ from torch's by {diff:.2e} (tolerance {TOLERANCE:g}): do not deploy "
                        "this export; report it with the policy and the onnxruntime version")
    print(f"checked: ONNX plans equal torch's within {diff:.1e} on the policy's reference observations")
    print(f"plan with it: python -m caveat.eval ... inference.backend=onnx inference.onnx_dir={out}")


if __name__ == "__main__":
    main()
