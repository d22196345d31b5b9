name: round19p
title: "Round 19 under the paper's protocol: its FM+AE L3 and L0 runs, ten trials per bin (30 bins x 10)"
# Round 19's runs (panel (c)'s cpu-scale cells, the same keys: under the same --root they are
# not trained again), evaluated as the paper does: ten trials in each seeded bin of test
# objects, the pile persisting between them, 30 bins = 300 trials of seed 7; the scripts and
# the expert on the same bins.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
models: [fm_ae]
levels: [L3, L0]
algos: [d4pg]
variants: [frozen]
seeds: [0, 1, 2]
eval_seed: 7
eval_episodes: 300
eval_bin_trials: 10

scales:
  tiny:
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    srl: {steps: 30}
    rl: {steps: 60, warmup: 64}
    eval_episodes: 4
    eval_bin_trials: 2
  cpu:
    dataset: {episodes: 1000, workers: 2}
    srl: {network: tiny, steps: 3000, batch_size: 16, lr: 0.001, in_memory: true, threads: 1}
    rl: {steps: 16000, robots: 1, warmup: 2000, updates_per_transition: 2.0,
         scripted_horizon: 10000, bc_weight: 1.0, bc_filter: false, checkpoint_every: 2000,
         log_every: 250}
