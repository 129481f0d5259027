#!/usr/bin/env bash
# Stage 1 of the windowed-teacher study (docs/studies/windowed-teacher.md, branch B), its declared
# commands in order, resumable: rerun this script after an interruption (or in a later session) and
# every stage continues where it stopped. Collections skip the episodes they hold, the DAgger round
# keeps its finished episodes and run, and the training resumes from its last checkpoint.
#
#   nohup bash scripts/windowed_teacher.sh > logs/windowed_teacher.log 2>&1 &
#
# PYTHON picks the interpreter (default: python); STAGES limits the stages (default: all).
set -euo pipefail
PY=${PYTHON:-python}
STAGES=${STAGES:-"collect train dagger eval"}
D=data/demos_w33
W='expert.window=33 expert.revive_dormant=false expert.progress_steps=0'   # the windowed teacher
BASE="[$D/small_noise,$D/small_noise_s1,$D/wide_noise,$D/wide_noise_s1]"

source "$(dirname "$0")/study_stages.sh"

if has collect; then
  collect_v1_data $D $W
fi

# every training ends the teacher's episodes at 99.9 % coverage (the page's amendment 1)
if has train; then
  train runs/teacher_v1 3000 data="$BASE" model=small train.end_at_coverage=99.9
fi

if has dagger; then  # teacher_v1 flies, the W = 33 expert labels; the round's fine-tune is teacher_v7
  stamp "DAgger round 0 (teacher_v1 flies)"
  $PY -m caveat.dagger policy=runs/teacher_v1 rounds=1 'betas=[0.5]' dataset=wide \
    dataset.families.two_rooms_wide=5 dataset.families.four_rooms_wide=4 dataset.families.complex_topology_wide=3 \
    dataset.families.occluded_long_room_wide=3 +dataset.families.complex_topology=3 +dataset.families.occluded_long_room=2 \
    "base_data=$BASE" $W out=data/dagger_w33 runs_dir=runs/dagger_w33 env.max_steps=200 workers=2 progress=false \
    'train_args=["train.max_steps=600","train.lr=3e-4","train.warmup_steps=50","train.end_at_coverage=99.9"]'
fi

if has eval; then
  out=docs/results/teacher_v7_complex_topology
  if [[ -f $out/summary.json ]]; then stamp "$out: kept"
  else
    stamp "evaluating teacher_v7 on complex_topology"
    $PY -m caveat.eval env=complex_topology checkpoint=runs/dagger_w33/round_0 ablation=none workers=2 progress=false \
      out_dir=$out
  fi
  $PY -m caveat.eval.report --pair $out docs/results/small_v7_complex_topology
fi
stamp "done: $STAGES"
