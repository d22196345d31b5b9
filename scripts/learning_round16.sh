#!/usr/bin/env bash
# Round 16 (docs/results.md, "Round 16"): round 15's runs under the paper's own evaluation
# protocol. "20 objects were randomly chosen from the test dataset for evaluation. Each
# robot performed 10 grasping trials": `rl eval --bin-trials 10` plays ten trials in each
# seeded bin of test objects, the pile persisting between them (a grasped object leaves it),
# 60 bins = 600 trials, seed 7. Every policy meets the same 60 bins at its first trial.
# Needs round 14's and 15's runs in OUT (default runs/learn). Resumable: a policy whose
# evalbins10_*.json is written is not evaluated again. Two evaluations run side by side.
#   bash scripts/learning_round16.sh [OUT]
set -euo pipefail
OUT="${1:-runs/learn}"
export OUT
job() {  # job RUN POLICY
  local run="$1" policy="$2" name
  name="$OUT/$run/evalbins10_$policy.json"
  [[ -s "$name" ]] && return 0
  graspsrl rl eval "$OUT/$run" --policy "$policy" --episodes 600 --bin-trials 10 --seed 7 \
    --json > "$name.tmp" && mv "$name.tmp" "$name"
}
export -f job
L3=(fm_aecpu14_bc10nobn_L3_s0 fm_aecpu14_bc10nobn_L3_s1 fm_aecpu15_bc10nobn_L3_s2 fm_aecpu15_bc10nobn_L3_s3)
L0=(fm_aecpu15_bc10nobn_L0_s0 fm_aecpu15_bc10nobn_L0_s1 fm_aecpu15_bc10nobn_L0_s2 fm_aecpu15_bc10nobn_L0_s3)
jobs=(
  "job ${L3[0]} actor" "job ${L0[0]} actor" "job ${L3[1]} actor" "job ${L0[1]} actor"
  "job ${L3[0]} scripted"  # the scripts through the first L3 run: the same bins
  "job ${L3[2]} actor" "job ${L0[2]} actor" "job ${L3[3]} actor" "job ${L0[3]} actor"
  "job ${L3[0]} scripted-clean" "job random15_bc10nobn_L3_s0 actor"
)
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} bash -c '{}'
