"""``python -m caveat.dagger [policy=caveat-small] [rounds=2] [betas=[0.5,0.25]] [dataset=small]
[base_data=[data/demos/small]]``: DAgger rounds with the map-based expert as labeller (docs/policy.md)."""

from __future__ import annotations

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


@quick_help("dagger", example="policy=caveat-small rounds=2 dataset=small workers=2")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="dagger")
@user_errors
def main(cfg) -> None:
    from caveat.dagger.rounds import run_dagger

    run_dagger(to_object(cfg))


register_configs()

if __name__ == "__main__":
    main()
