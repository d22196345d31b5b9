name: round32p
title: "Round 32 under the paper's protocol: its BC-weight-10 truth-scene runs in v4, ten trials per bin (30 bins x 10)"
# Round 32's runs (round 27 with bc_weight 10; the same keys: under round 32's --root they are
# not trained again), evaluated as the paper does: ten trials in each seeded bin of test
# objects, the pile persisting between them (a grasped object leaves it), 30 bins = 300 trials
# of seed 7, paired with the calibration's protocol-cpu records of the scripts and the expert
# on the same bins, and with round 27p. No curve: the snapshots' curves are round 32's.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
eval_bin_trials: 10
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 10.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc-w10, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    eval_bin_trials: 2
