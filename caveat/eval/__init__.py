"""Evaluation: trials from seeded starts, coverage against distance, ablations, reports.

``python -m caveat.eval env=... planner=caveat|expert|nearest_frontier|random_walk trials=N seed=S
out_dir=DIR checkpoint=PATH [ablation=rolling|sdf|expert|sampler|baselines] [runner=local|ray]``.
"""
