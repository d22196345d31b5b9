#!/usr/bin/env bash
# The learning experiment behind docs/results.md ("Does RL learn?"), on one 2-core CPU machine.
#
#   bash scripts/learning_experiment.sh [OUT=runs/learn] [STAGE=all]
#
# STAGE: data | configs (write the config files) | rl (SRL and RL jobs, two at a time) | eval |
# plot | all. Every stage resumes (re-running skips what is done),
# and every artifact is reproducible from the seeds below.
#
# Layout: a cpu-preset dataset of scripted episodes on train objects (the SRL data *and* the
# RL replay's prefill) and one on test objects (SRL probes); FM+AE encoders at L3 and L0;
# D4PG runs with one robot each (serial backend: robot and learner take turns in one process,
# one core per run, two runs side by side on the two cores): truth (2 seeds), random L3,
# FM+AE L3 (2 seeds), FM+AE L0 (any-object reward), truth with 5-step returns; then a paired
# evaluation of every actor and both scripted policies on the same 100 test bins.
set -euo pipefail
OUT="${1:-runs/learn}"
STAGE="${2:-all}"
EPISODES="${EPISODES:-1000}"          # scripted train-object episodes (prefill + SRL data)
TEST_EPISODES="${TEST_EPISODES:-100}" # test-object episodes (SRL probes)
SRL_STEPS="${SRL_STEPS:-3000}"
SRL_NETWORK="${SRL_NETWORK:-tiny}"
RL_STEPS="${RL_STEPS:-6000}"
EVAL_EPISODES="${EVAL_EPISODES:-100}"
# COLLECT_CONFIG=file: a `collect --config` file whose `world:` section changes the world (round 5:
# scripts/world_grip12.yaml); the RL runs get the same world (`rl train --world`).
COLLECT_CONFIG="${COLLECT_CONFIG:-}"
WORLD_ARGS=()
[[ -n "$COLLECT_CONFIG" ]] && WORLD_ARGS=(--config "$COLLECT_CONFIG")
mkdir -p "$OUT"
export OMP_NUM_THREADS=1

stage() { [[ "$STAGE" == all || "$STAGE" == "$1" ]]; }

if stage data; then
  graspsrl collect "$OUT/data" --preset cpu "${WORLD_ARGS[@]}" --episodes "$EPISODES" --workers 2 \
    --seed 0 --resume
  graspsrl collect "$OUT/test" --preset cpu "${WORLD_ARGS[@]}" --split test \
    --episodes "$TEST_EPISODES" --workers 2 --seed 1 --resume
  graspsrl preprocess "$OUT/data" --levels L0,L3 --workers 2
  graspsrl preprocess "$OUT/test" --levels L0,L3 --workers 2
  graspsrl inspect "$OUT/data" --json > "$OUT/data.json"
fi

write_configs() {
  cat > "$OUT/srl.yaml" <<YAML
network: $SRL_NETWORK
batch_size: 16
lr: 0.001
num_workers: 0
in_memory: true
threads: 1
eval_every: 500
checkpoint_every: 500
YAML
  # Round 12: the same at the cpu network size (~16 samples/s on one core here).
  sed -e 's/^network: .*/network: cpu/' -e 's/^checkpoint_every: .*/checkpoint_every: 250/' \
    "$OUT/srl.yaml" > "$OUT/srl_cpu.yaml"
  echo "log_every: 50" >> "$OUT/srl_cpu.yaml"
  # The cpu preset with: a warm-up of 6000 transitions, i.e. nearly all of the ~6.35k the
  # prefill holds (so the learner takes ~350 updates on stored data alone and then one per
  # online transition), the scripted probability decaying over 4500 updates, the paper's
  # protocol (10 trials per 50 attempts). A first run with warmup 4000 (~2.35k updates on
  # stored data before any robot acted) overestimated Q and never learned to terminate; see
  # docs/results.md.
  cat > "$OUT/rl.yaml" <<YAML
warmup: 6000
scripted_horizon: 4500
checkpoint_every: 2000
log_every: 250
YAML
  # Round 3 (the reported runs): the cpu preset plus an unfiltered behaviour-cloning term in
  # the actor's loss (bc_weight 1, bc_filter false: TD3+BC's form; not in the paper, which is
  # silent on learning from the scripted data beyond replaying it), a warm-up of 2000, so the
  # learner takes 2 x 4351 updates on the prefilled data before the robot's first step, then
  # 2 updates per online transition. A Q-filtered first try (Nair et al.) overestimated Q
  # (0.6 on replay after 3k offline updates) and switched its own BC term off; see results.
  cat > "$OUT/rl_bc.yaml" <<YAML
warmup: 2000
updates_per_transition: 2.0
scripted_horizon: 10000
bc_weight: 1.0
bc_filter: false
checkpoint_every: 2000
log_every: 250
YAML
  # Round 4: the same with bc_weight 0.2. TD3+BC weighs its BC term against Q scaled by
  # alpha / mean|Q| with alpha = 2.5; with |Q| ~ 0.3-0.5 here that is a BC weight of ~0.1-0.2
  # relative to Q, where round 3's bc_weight 1 anchored the actor on the script.
  sed 's/^bc_weight: 1.0$/bc_weight: 0.2/' "$OUT/rl_bc.yaml" > "$OUT/rl_bc02.yaml"
  # Round 6: bc_weight 10. At bc_weight 1 the truth actor places the gripper 2.3 cm (median)
  # from the target, where the script's mean action is on it: ||pi - a||^2 at 2 cm is
  # ~0.01 in action units, too weak against the critic's gradient to pin the placement.
  sed 's/^bc_weight: 1.0$/bc_weight: 10.0/' "$OUT/rl_bc.yaml" > "$OUT/rl_bc10.yaml"
  # Round 7: bc_weight 30 and 100. At 10 the truth actor still places the gripper 2.0-2.15 cm
  # from the target (the script: 1.0 cm); the BC gradient at a 2 cm error, 2*lambda*0.1 in
  # action units, is still of the order of the critic's. (Round 7 found it is not the critic:
  # cloning alone aims as loosely, scripts/bc_aim_probe.py.)
  sed 's/^bc_weight: 1.0$/bc_weight: 30.0/' "$OUT/rl_bc.yaml" > "$OUT/rl_bc30.yaml"
  sed 's/^bc_weight: 1.0$/bc_weight: 100.0/' "$OUT/rl_bc.yaml" > "$OUT/rl_bc100.yaml"
  # Round 8: bc_weight 10 without BatchNorm in the actor and critic: cloning alone aims
  # 1.43 cm off with it and 1.11 cm without (scripts/bc_aim_probe.py).
  { cat "$OUT/rl_bc10.yaml"; echo "batch_norm: false"; } > "$OUT/rl_bc10nobn.yaml"
  # Round 9: round 8 with the truth inputs standardised by the prefill's statistics
  # (truth_standardize): cloning alone aims 0.96 cm off so, against 1.11 cm raw.
  { cat "$OUT/rl_bc10nobn.yaml"; echo "truth_standardize: true"; } > "$OUT/rl_bc10nobnstd.yaml"
  # Round 14: round 8's settings with the BC term on scripted rows only (bc_source: scripted):
  # unfiltered BC on every row also clones the actor's own online transitions (7,661 of the
  # 14,005 rows at 24k updates in round 13).
  { cat "$OUT/rl_bc10nobn.yaml"; echo "bc_source: scripted"; } > "$OUT/rl_bc10nobnscr.yaml"
}

srl_job() {  # LEVEL: FM+AE on the train dataset, then its probes on the test objects
  local run="$OUT/srl_fm_ae_$1"
  rm -f "$run.failed"
  if graspsrl srl train "$OUT/data" --model fm_ae --level "$1" --out "$run" --preset cpu \
      --config "$OUT/srl.yaml" --steps "$SRL_STEPS" --resume > "$run.log" 2>&1 &&
    graspsrl srl eval "$run" "$OUT/test" --json > "$run/eval_test.json"; then
    touch "$run.done"
  else
    touch "$run.failed"
  fi
}

srl6k_job() {  # round 4: the L3 encoder trained on from 3000 to 6000 steps (probe R2 0.866 at 3000)
  local run="$OUT/srl_fm_ae_L3_6k"
  rm -f "$run.failed"
  while [[ ! -f "$OUT/srl_fm_ae_L3.done" ]]; do sleep 10; done
  [[ -d "$run" ]] || cp -r "$OUT/srl_fm_ae_L3" "$run"
  if graspsrl srl train "$OUT/data" --model fm_ae --level L3 --out "$run" --preset cpu \
      --config "$OUT/srl.yaml" --steps 6000 --resume > "$run.log" 2>&1 &&
    graspsrl srl eval "$run" "$OUT/test" --json > "$run/eval_test.json"; then
    touch "$run.done"
  else
    touch "$run.failed"
  fi
}

srlcpu_job() {  # LEVEL [STEPS] [RUN]: round 13, FM+AE at the cpu size (srl_cpu.yaml), then its probes
  local run="${3:-$OUT/srl_fm_aecpu_$1}"
  rm -f "$run.failed"
  if graspsrl srl train "$OUT/data" --model fm_ae --level "$1" --out "$run" --preset cpu \
      --config "$OUT/srl_cpu.yaml" --steps "${2:-$SRL_STEPS}" --resume > "$run.log" 2>&1 &&
    graspsrl srl eval "$run" "$OUT/test" --json > "$run/eval_test.json" &&
    graspsrl srl eval "$run" "$OUT/test" --fit-data "$OUT/data" --json > "$run/eval_test_fit.json"; then
    touch "$run.done"
  else
    touch "$run.failed"
  fi
}

srlcpu_more_job() {  # LEVEL STEPS: a copy of srl_fm_aecpu_LEVEL trained on to STEPS, and its probes
  local src="$OUT/srl_fm_aecpu_$1" run="$OUT/srl_fm_aecpu_$1_$2"
  while [[ ! -f "$src.done" ]]; do
    [[ -f "$src.failed" ]] && { echo "skip $run: $src failed" >&2; return 1; }
    sleep 10
  done
  [[ -d "$run" ]] || cp -r "$src" "$run"
  srlcpu_job "$1" "$2" "$run"
}

more_job() {  # SRC NAME ENCODER LEVEL SEED STEPS: a copy of run SRC trained on to STEPS updates
  local src="$1" name="$2" encoder="$3" level="$4" seed="$5" steps="$6"
  # SRC is done when its 600-bin evaluation is written (or SRC.done is there)
  while [[ ! -f "$OUT/$src.done" && ! -s "$OUT/$src/eval600_actor.json" ]]; do
    [[ -f "$OUT/$src.failed" ]] && { echo "skip $name: $src failed" >&2; return 1; }
    sleep 10
  done
  if [[ ! -d "$OUT/$name" ]]; then  # the copy leaves SRC's evaluation where it is
    mkdir -p "$OUT/$name"
    cp -r "$OUT/$src/checkpoint" "$OUT/$src/config.json" "$OUT/$src/metrics.jsonl" "$OUT/$name/"
  fi
  RL_STEPS="$steps" rl_job "$name" "$encoder" "$level" "$seed"
}

rl_job() {  # NAME ENCODER LEVEL SEED [flags]: one D4PG run, one robot, one core
  local name="$1" encoder="$2" level="$3" seed="$4"
  shift 4
  local config="$OUT/rl.yaml"
  [[ "$name" == *_bc_* ]] && config="$OUT/rl_bc.yaml"
  [[ "$name" == *_bc02_* ]] && config="$OUT/rl_bc02.yaml"
  [[ "$name" == *_bc10_* ]] && config="$OUT/rl_bc10.yaml"
  [[ "$name" == *_bc30_* ]] && config="$OUT/rl_bc30.yaml"
  [[ "$name" == *_bc100_* ]] && config="$OUT/rl_bc100.yaml"
  [[ "$name" == *_bc10nobn_* ]] && config="$OUT/rl_bc10nobn.yaml"
  [[ "$name" == *_bc10nobnstd_* ]] && config="$OUT/rl_bc10nobnstd.yaml"
  [[ "$name" == *_bc10nobnscr_* ]] && config="$OUT/rl_bc10nobnscr.yaml"
  if [[ "$encoder" == "$OUT"/srl_* ]]; then
    while [[ ! -f "$encoder.done" ]]; do  # its encoder is still training
      [[ -f "$encoder.failed" ]] && { echo "skip $name: $encoder failed" >&2; return 1; }
      sleep 10
    done
  fi
  local world=()
  [[ -n "$COLLECT_CONFIG" ]] && world=(--world "$COLLECT_CONFIG")
  graspsrl rl train --encoder "$encoder" --level "$level" --algo d4pg --out "$OUT/$name" "${world[@]}" \
    --preset cpu --config "$config" --robots 1 --backend serial --learner-threads 1 \
    --prefill "$OUT/data" --seed "$seed" --steps "$RL_STEPS" --resume "$@" \
    > "$OUT/$name.log" 2>&1
}

[[ "$STAGE" == configs ]] && { write_configs; exit 0; }  # just the config files

if stage srl || stage rl; then
  write_configs
  # Two slots (the two cores), jobs in an order that never waits long on an encoder.
  jobs=(
    "srl_job L3"
    "rl_job truth2_s0 truth L3 0"
    "srl_job L0"
    "rl_job truth2_s1 truth L3 1"
    "rl_job fm_ae2_L3_s0 $OUT/srl_fm_ae_L3 L3 0"
    "rl_job fm_ae2_L3_s1 $OUT/srl_fm_ae_L3 L3 1"
    "rl_job fm_ae2_L0_s0 $OUT/srl_fm_ae_L0 L0 0"
    "rl_job random2_L3_s0 random L3 0 --network $SRL_NETWORK"
    "rl_job truth2_n5_s0 truth L3 0 --n-step 5"
    # round 3 (RL_STEPS=16000; truth_bc_s0 ran 22000)
    "rl_job truth_bc_s0 truth L3 0"
    "rl_job fm_ae_bc_L3_s0 $OUT/srl_fm_ae_L3 L3 0"
    "rl_job truth_bc_s1 truth L3 1"
    "rl_job truth_bc_n5_s0 truth L3 0 --n-step 5"
    "rl_job fm_ae_bc_L0_s0 $OUT/srl_fm_ae_L0 L0 0"
    "rl_job fm_ae_bc_L3_s1 $OUT/srl_fm_ae_L3 L3 1"
    "rl_job random_bc_L3_s0 random L3 0 --network $SRL_NETWORK"
    # round 4 (RL_STEPS=16000): bc_weight 0.2
    "rl_job truth_bc02_s0 truth L3 0"
    "rl_job fm_ae_bc02_L3_s0 $OUT/srl_fm_ae_L3 L3 0"
    # round 4: round 3's settings on the L3 encoder trained on to 6000 steps
    "srl6k_job"
    "rl_job fm_ae6k_bc_L3_s0 $OUT/srl_fm_ae_L3_6k L3 0"
    "rl_job fm_ae6k_bc_L3_s1 $OUT/srl_fm_ae_L3_6k L3 1"
  )
  # JOBS_FILE=path replaces the list above with its lines (round 5: scripts/learning_round5.jobs).
  if [[ -n "${JOBS_FILE:-}" ]]; then mapfile -t jobs < <(grep -Ev '^\s*(#|$)' "$JOBS_FILE"); fi
  export -f srl_job srl6k_job srlcpu_job srlcpu_more_job more_job rl_job
  export OUT SRL_STEPS RL_STEPS COLLECT_CONFIG
  # SKIP="regex" leaves out jobs already running elsewhere (e.g. SKIP="srl_job L3").
  printf '%s\n' "${jobs[@]}" | grep -Ev "^(${SKIP:-__none__})\$" | xargs -P 2 -I{} bash -c '{}'
fi

if stage eval; then
  # EVAL_RUNS="a b" evaluates those runs instead of the list below; the scripted policies are
  # evaluated through the first run of the list, on the same bins.
  names="${EVAL_RUNS:-truth2_s0 truth2_s1 fm_ae2_L3_s0 fm_ae2_L3_s1 fm_ae2_L0_s0 random2_L3_s0 truth2_n5_s0 \
    truth_bc_s0 truth_bc_s1 truth_bc_n5_s0 fm_ae_bc_L3_s0 fm_ae_bc_L3_s1 fm_ae_bc_L0_s0 random_bc_L3_s0 \
    truth_bc02_s0 fm_ae_bc02_L3_s0 fm_ae6k_bc_L3_s0 fm_ae6k_bc_L3_s1}"
  ref=""
  for name in $names; do
    [[ -d "$OUT/$name" ]] || continue
    ref="${ref:-$name}"
    [[ -f "$OUT/$name/eval_actor.json" ]] || graspsrl rl eval "$OUT/$name" \
      --episodes "$EVAL_EPISODES" --seed 7 --json > "$OUT/$name/eval_actor.json"
  done
  for policy in scripted scripted-clean; do  # the same 100 bins (paired by seed 7)
    [[ -z "$ref" || -f "$OUT/eval_$policy.json" ]] || graspsrl rl eval "$OUT/$ref" --policy "$policy" \
      --episodes "$EVAL_EPISODES" --seed 7 --json > "$OUT/eval_$policy.json"
  done
fi

if stage plot; then
  rate() { python -c "import json,sys;print(json.load(open(sys.argv[1]))['success_rate'])" "$1"; }
  graspsrl rl plot "$OUT"/truth_bc_s0 "$OUT"/truth_bc_s1 "$OUT"/fm_ae_bc_L3_s0 "$OUT"/fm_ae_bc_L3_s1 \
    "$OUT"/fm_ae_bc_L0_s0 "$OUT"/random_bc_L3_s0 --x transitions --window 4 --out docs/learning_curves.png \
    --line "scripted=$(rate "$OUT/eval_scripted.json")" \
    --line "scripted-clean=$(rate "$OUT/eval_scripted-clean.json")" \
    --title "D4PG, 1 robot, replay prefilled with $EPISODES scripted episodes"
fi
