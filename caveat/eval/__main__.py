"""``python -m caveat.eval``: see :mod:`caveat.eval` and ``configs/eval.yaml``."""

from __future__ import annotations

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.errors import user_errors


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
@user_errors
def main(cfg) -> None:
    from caveat.eval.run import evaluate
    from caveat.eval.tasks import load

    out, summary = evaluate(to_object(cfg))
    task = load(summary["task"])
    print(task.markdown(summary).split("\n", 2)[2])
    print(f"\nwrote {out}/" + ", ".join(task.outputs))


register_configs()

if __name__ == "__main__":
    main()
