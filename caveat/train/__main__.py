"""``python -m caveat.train [model=small|medium|paper] [train=cpu|paper|quick] [data=[...]] [resume=true]``.

With no arguments it trains ``model=small`` with ``train=cpu`` on every demo file under
``data/demos`` (the collection entry point's default output). Multi-process:
``torchrun --nproc_per_node=K -m caveat.train ...`` (DDP; gloo on CPU, nccl on GPU).
"""

from __future__ import annotations

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


@quick_help("train", example="model=small train=quick 'data=[data/demos/small]'")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
@user_errors
def main(cfg) -> None:
    from caveat.common.sweep import job_dir, record_job, sweep_job, train_rows
    from caveat.train.trainer import train

    with sweep_job("train"):
        c = to_object(cfg)
        if c.run_dir is None and not c.resume and job_dir() is not None:  # a multirun job: its own folder
            c.run_dir = str(job_dir())
        run = train(c)
        record_job("train", train_rows(run), run)


register_configs()

if __name__ == "__main__":
    main()
