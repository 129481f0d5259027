#!/usr/bin/env bash
# The capacity study of docs/studies/capacity.md, its declared commands in order, resumable: rerun this
# script after an interruption (or in a later session) and every stage continues where it stopped.
# Collections skip the episodes they hold (a different configuration is an error, never overwritten),
# the DAgger round keeps its finished episodes and run, and each training resumes from its last
# checkpoint (resume=true) or is skipped when its final step is saved.
#
#   nohup bash scripts/capacity_study.sh > logs/capacity.log 2>&1 &
#
# PYTHON picks the interpreter (default: python). STAGES limits the stages run (default: all), e.g.
# STAGES="collect dagger small" for the baseline half.
set -euo pipefail
PY=${PYTHON:-python}
STAGES=${STAGES:-"collect dagger small medium eval"}
D=data/demos
OLD='expert.revive_dormant=false expert.progress_steps=0'   # the expert as v7's data saw it
BASE="[$D/small_noise,$D/small_noise_s1,$D/wide_noise,$D/wide_noise_s1]"
ROUND="[$D/small_noise,$D/small_noise_s1,$D/wide_noise,$D/wide_noise_s1,data/dagger_v1/round_0]"

source "$(dirname "$0")/study_stages.sh"

if has collect; then
  collect_v1_data $D $OLD
fi

if has dagger; then
  # v7's round-0 data, flown by v1 (its weights from git) and labelled by the expert, as v7's was
  mkdir -p runs/v1
  for f in model.safetensors policy.json reference.npz; do
    [[ -f runs/v1/$f ]] || git show cfaaa3c:assets/policies/caveat-small/$f > runs/v1/$f
  done
  stamp "DAgger round 0 (v1 flies)"
  $PY -m caveat.dagger policy=runs/v1 rounds=1 'betas=[0.5]' dataset=wide \
    dataset.families.two_rooms_wide=5 dataset.families.four_rooms_wide=4 dataset.families.complex_topology_wide=3 \
    dataset.families.occluded_long_room_wide=3 +dataset.families.complex_topology=3 +dataset.families.occluded_long_room=2 \
    "base_data=$BASE" $OLD out=data/dagger_v1 runs_dir=runs/dagger_v1 env.max_steps=200 workers=2 progress=false \
    'train_args=["train.max_steps=600","train.lr=3e-4","train.warmup_steps=50"]'
fi

if has small; then  # the baseline at fixed data
  train runs/small_v1 3000 data="$BASE" model=small
  train runs/small_v7 600 data="$ROUND" model=small init_from=runs/small_v1 train.lr=3e-4 train.warmup_steps=50
fi

if has medium; then
  train runs/medium_v1 3000 data="$BASE" model=medium
  train runs/medium_v7 600 data="$ROUND" model=medium init_from=runs/medium_v1 train.lr=3e-4 train.warmup_steps=50
fi

if has eval; then
  for m in small medium; do
    out=docs/results/${m}_v7_complex_topology
    if [[ -f $out/summary.json ]]; then stamp "$out: kept"; continue; fi
    stamp "evaluating $m on complex_topology"
    $PY -m caveat.eval env=complex_topology checkpoint=runs/${m}_v7 ablation=none workers=2 progress=false out_dir=$out
  done
  R=docs/results
  $PY -m caveat.eval.report --pair $R/medium_v7_complex_topology $R/small_v7_complex_topology
  $PY -m caveat.eval.report --pair $R/medium_v7_complex_topology $R/v17_escape_complex_topology:caveat
fi
stamp "done: $STAGES"
