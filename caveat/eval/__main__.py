"""``python -m caveat.eval``: evaluate planners (the policy, the expert, baselines) on trials from seeded
starts, coverage against distance, ablations and paired comparisons (:mod:`caveat.eval`)."""

from __future__ import annotations

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


@quick_help("eval", example="env=occluded_long_room_test planner=expert trials=4 out_dir=runs/eval/expert")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
@user_errors
def main(cfg) -> None:
    from caveat.common.sweep import eval_rows, job_dir, record_job, sweep_job
    from caveat.eval.evaluations import load
    from caveat.eval.run import evaluate

    with sweep_job("eval"):
        c = to_object(cfg)
        if c.out_dir is None and job_dir() is not None:  # a multirun job: its own folder of the sweep
            c.out_dir = str(job_dir())
        out, summary = evaluate(c)
        task = load(summary["task"])
        print(task.markdown(summary).split("\n", 2)[2])
        print(f"\nwrote {out}/" + ", ".join(task.outputs))
        record_job("eval", eval_rows(summary), out)


register_configs()

if __name__ == "__main__":
    main()
