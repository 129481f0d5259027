"""``python -m caveat.eval``: see :mod:`caveat.eval` and ``configs/eval.yaml``."""

from __future__ import annotations

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.errors import user_errors


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
@user_errors
def main(cfg) -> None:
    from caveat.eval.run import evaluate

    out, summary = evaluate(to_object(cfg))
    if summary.get("task") == "servoing":
        from caveat.eval.servo import markdown

        print(markdown(summary, summary["env"]).split("\n", 2)[2])
        print(f"\nwrote {out}/summary.json, summary.md, success.png, approaches.png")
        return
    from caveat.eval.report import markdown

    print(markdown(summary, f"{summary['env']}").split("\n", 2)[2])
    print(f"\nwrote {out}/summary.json, summary.md, coverage_vs_distance.png")


register_configs()

if __name__ == "__main__":
    main()
