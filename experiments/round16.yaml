name: round16
title: "Round 16: round 15's runs under the paper's protocol, ten trials per bin (60 bins x 10)"
# Round 16 as its job list ran it: round 15's runs (the same keys: under round 15's --root they
# are not trained again) evaluated as the paper does: ten trials in each seeded bin of test
# objects, the pile persisting between them (a grasped object leaves it), 60 bins = 600
# trials of seed 7; the scripts and the expert on the same bins.
# The learning study's setting (rounds 2-16): the v1 world, a cpu-preset dataset of 1,000
# scripted train-object episodes (the SRL data and every RL run's replay prefill) and 100
# test-object episodes for the SRL probes; one robot per RL run, driven inline with its
# learner on one core; each actor evaluated on paired test bins (eval_seed) beside the scripts
# and the expert on the same bins.
dataset: {episodes: 1000, seed: 0, workers: 2, world: {world_version: v1}}
probe: {episodes: 100, seed: 1}
rl_backend: inline
prefill: true
eval_seed: 7
eval_episodes: 600
eval_bin_trials: 10
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 10.0, bc_filter: false, batch_norm: false,
     checkpoint_every: 2000, log_every: 250, steps: 16000}
levels: [L3]
models:
  - {label: fm_aecpu, model: fm_ae, srl: {network: cpu, checkpoint_every: 250, log_every: 50, steps: 1500},
     levels: [L3, L0], seeds: [0, 1, 2, 3]}
  - {label: random, model: random, srl: {network: cpu}}


# How each stage is sized at each scale, over the settings above. `cpu` is what the round ran
# (the cpu presets of every stage with the settings above); `tiny` runs every stage in minutes.
scales:
  tiny:
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    probe: {episodes: 4}
    srl: {network: tiny, steps: 30}
    rl: {steps: 60, warmup: 64}
    eval_episodes: 4
    eval_bin_trials: 2
