#!/usr/bin/env bash
# The cpu-preset experiment behind docs/results.md (2 CPU cores, about an hour).
# Usage: bash scripts/cpu_experiment.sh [OUT=runs/cpu] [RL_STEPS=6000]
set -euo pipefail
OUT="${1:-runs/cpu}"
RL_STEPS="${2:-6000}"
SRL_STEPS="${SRL_STEPS:-1500}"
mkdir -p "$OUT"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-2}"

# 1. datasets: scripted episodes on train objects (SRL training) and on test objects (SRL eval)
graspsrl collect "$OUT/data" --preset cpu --episodes "${EPISODES:-240}" --workers 2 --seed 0 --resume
graspsrl collect "$OUT/test" --preset cpu --split test --episodes "${TEST_EPISODES:-48}" --workers 2 --seed 1 --resume
graspsrl preprocess "$OUT/data" --levels L0,L3 --workers 2
graspsrl preprocess "$OUT/test" --levels L0,L3 --workers 2
graspsrl inspect "$OUT/data" --json > "$OUT/data.json"

# 2. SRL: fm_ae and beta_vae at L0 and L3, evaluated on held-out test-object episodes
for model in fm_ae beta_vae; do
  for level in L3 L0; do
    run="$OUT/srl_${model}_${level}"
    graspsrl srl train "$OUT/data" --model "$model" --level "$level" --out "$run" \
      --preset "${SRL_PRESET:-cpu}" --steps "$SRL_STEPS" --resume
    graspsrl srl eval "$run" "$OUT/test" --json > "$run/eval_test.json"
  done
done

# 3. RL: D4PG on the frozen fm_ae L3 encoder, 2 robots sharing one replay
cat > "$OUT/rl.yaml" <<YAML
scripted_horizon: $((RL_STEPS * 3 / 4))
YAML
graspsrl rl train --encoder "$OUT/srl_fm_ae_L3" --level L3 --algo d4pg --out "$OUT/d4pg_L3" \
  --robots 2 --preset cpu --steps "$RL_STEPS" --config "$OUT/rl.yaml" --resume
graspsrl rl eval "$OUT/d4pg_L3" --episodes 100 --json > "$OUT/d4pg_L3/eval_actor.json"
graspsrl rl eval "$OUT/d4pg_L3" --episodes 100 --policy scripted --json > "$OUT/d4pg_L3/eval_scripted.json"
graspsrl rl plot "$OUT/d4pg_L3" --out "$OUT/d4pg_L3_curve.png" \
  --baseline "$(python -c "import json;print(json.load(open('$OUT/d4pg_L3/eval_scripted.json'))['success_rate'])")"
