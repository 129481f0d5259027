# @package _global_
# task=exploration (default): map-free exploration, the paper's main task.
task: exploration
