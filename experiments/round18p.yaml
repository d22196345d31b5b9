name: round18p
title: "Round 18 under the paper's protocol: its truth-plan runs, ten trials per bin (30 bins x 10)"
# Round 18's runs (the same keys: under round 18's --root they are not trained again),
# evaluated as the paper does: ten trials in each seeded bin of test objects, the pile
# persisting between them (a grasped object leaves it), 30 bins = 300 trials of seed 7; the
# scripts and the expert on the same bins.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: inline
eval_seed: 7
eval_episodes: 300
eval_bin_trials: 10
rl: {robots: 1, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 6000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-plan, model: truth-plan}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1}
    eval_episodes: 4
    eval_bin_trials: 2
