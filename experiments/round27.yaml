name: round27
title: "Round 27: round 23 in the v4 world (truth-scene D4PG, success-filtered BC, online from the script)"
# The first learning round in the v4 world (docs/world.md: v3 with an 11.5 cm stroke, the
# calibration's row that holds the issue's fallback: the expert at 80.0 %, the collected
# script at 31.3 % and the noise-free script at ~36 % on the 300 paired test bins of seed 7).
# Round 23's configuration, unchanged: truth-scene D4PG (the 60-number state of the expert's
# inputs), two robots in their own processes, 12k updates, no prefill, the collected script
# (sigma 0.05) exploring with a probability that decays from 1 to 0.05 over the first 3k
# updates, the Q-filtered BC term on the script's successful episodes only (bc_source:
# scripted-success), no expert anywhere; the final actor on the 300 paired test bins of seed 7
# beside both scripts and the expert. Round 23 (v3: 48.7 % over three seeds, the script 33.7 %,
# the expert 83.7 %) is the same configuration in the world before.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
