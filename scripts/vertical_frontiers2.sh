#!/usr/bin/env bash
# The second version's runs of docs/studies/vertical-frontiers.md, in order; a finished result is kept.
# PYTHON picks the interpreter (default: python).
set -euo pipefail
PY=${PYTHON:-python}
for env in building_test building_2f_test building_2f; do
  out=docs/results/vertical_frontiers2_$env
  [[ -f $out/summary.json ]] && continue
  $PY -m caveat.eval env=$env planner=expert expert.vp_lift=0.5 layouts=1 starts=1 budget=scene workers=1 \
      progress=false out_dir=$out
done
for env in complex_topology_test occluded_long_room_test; do
  out=docs/results/vertical_frontiers2_$env
  [[ -f $out/summary.json ]] && continue
  $PY -m caveat.eval planner=expert env=$env expert.vp_lift=0.5 workers=1 trial_plots=0 progress=false out_dir=$out
done
