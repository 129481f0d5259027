# Helpers of the resumable study scripts (capacity_study.sh, windowed_teacher.sh), sourced by them after
# they set PY (the interpreter) and STAGES (the stages to run).

has() { [[ " $STAGES " == *" $1 "* ]]; }
stamp() { echo "[$(date -u +%H:%M:%S)] $*"; }

# collect_v1_data DIR ARGS...: the four collections of v1's recipe into DIR (dataset=small seeds 0 and 1,
# dataset=wide seeds 0 and 1, corrective noise 0.3) with the expert settings ARGS; each skips the episodes
# it already holds
collect_v1_data() {
  local d=$1; shift
  stamp "collections"
  $PY -m caveat.expert.collect dataset=small expert.demo_noise_p=0.3 "$@" workers=2 progress=false out="$d/small_noise"
  $PY -m caveat.expert.collect dataset=small seed=1 expert.demo_noise_p=0.3 "$@" workers=2 progress=false out="$d/small_noise_s1"
  $PY -m caveat.expert.collect dataset=wide seed=0 expert.demo_noise_p=0.3 "$@" workers=2 progress=false out="$d/wide_noise"
  $PY -m caveat.expert.collect dataset=wide seed=1 expert.demo_noise_p=0.3 "$@" workers=2 progress=false out="$d/wide_noise_s1"
}

# train RUN_DIR MAX_STEPS ARGS...: a new run, the resumed run, or nothing when step MAX_STEPS is saved
train() {
  local run=$1 steps=$2; shift 2
  if [[ -f $run/checkpoints/step_$(printf %08d "$steps").pt ]]; then stamp "$run: finished, kept"; return; fi
  local resume=()
  if compgen -G "$run/checkpoints/step_*.pt" > /dev/null; then resume=(resume=true); fi
  stamp "$run: training to step $steps ${resume[*]}"
  $PY -m caveat.train "$@" run_dir="$run" train.max_steps="$steps" progress=false "${resume[@]}"
}
