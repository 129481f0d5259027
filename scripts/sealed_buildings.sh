#!/usr/bin/env bash
# Issue 39, item 1: the building part of the sealed test split (docs/evaluation.md, "The sealed test split")
# for the shipped policy, beside the expert and the random walk: `building_test` layouts 100-109 x 4 starts
# and the sealed mesh `lab_building.obj` (12 starts), each with its scene budget. Resumable: rerun it after
# an interruption and each evaluation flies only its missing trials (out_dir/partial_trials); a finished
# one (its summary.json written) is kept.
#
#   PYTHON=.venv/bin/python nohup bash scripts/sealed_buildings.sh >> logs/sealed_buildings.log 2>&1 &
set -euo pipefail
PY=${PYTHON:-python}
POLICY=${POLICY:-assets/policies/caveat-small}
NAME=${NAME:-v7}
R=docs/results
source "$(dirname "$0")/study_stages.sh"

sealed() {  # sealed OUT ARGS...: one final evaluation of the three planners, unless its summary exists
  local out=$1; shift
  if [[ -f $out/summary.json ]]; then stamp "$out: kept"; return; fi
  stamp "$out: flying"
  $PY -m caveat.eval ablation=baselines checkpoint="$POLICY" final=true budget=scene workers=2 progress=false \
    trial_plots=4 out_dir="$out" "$@"
}

sealed $R/sealed_${NAME}_building_test env=building_test first_layout=100 layouts=10 starts=4
sealed $R/sealed_${NAME}_lab_building env=mesh env.mesh.path=assets/meshes/lab_building.obj starts=12
stamp "done"
