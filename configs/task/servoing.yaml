# @package _global_
# task=servoing: target-directed visual servoing toward a wall-mounted tag (paper Sec. III-C).
# Collection and evaluation also pick the servoing scenes and expert (configs/task_collect, task_eval);
# training reads data/servoing and writes runs/servoing.
task: servoing
