name: round17
title: "Round 17: D4PG on the expert's inputs (truth-scene) in the v3 world, online from the script"
# The first learning round in the v3 world (docs/world.md: the expert at 83.7 %, the paper's
# script at 35.7 % on the same 300 bins). The upper-bound input: the 60-number truth-scene
# state (the 12 of truth and the expert's 48 inputs: the target's top-view extent and axis,
# its neighbours, the walls).
# No prefill (no dataset holds scene truth) and no expert anywhere: the collected script
# (σ 0.05) explores, with a probability that decays from 1 to 0.05 over the first 3k learner
# updates, and a Q-filtered behaviour-cloning term (Nair et al.) on its rows only. One robot
# driven inline with its learner on one core; 6k updates (≤ 60 min a run on this machine);
# the final actor on 300 paired test bins of seed 7 (the calibration's bins 0-299), beside
# the scripts and the expert on the same bins.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: inline
eval_seed: 7
eval_episodes: 300
rl: {robots: 1, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 6000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1}
    eval_episodes: 4
