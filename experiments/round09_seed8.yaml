name: round09_seed8
title: "Round 9: standardised truth inputs (BC weight 10, no BatchNorm), seed-8 bins"
# Round 9 as its job list ran it: round 8 with the truth inputs standardised by the prefill's
# mean and std, 30k updates, two seeds, 600 paired test bins of seed 7, then 600 of seed 8
# (round09_seed8) and 600 of seed 9 (round09_seed9); round 8's runs beside them on the same
# bins (the same keys as round08's: under one --root they train once).
# The learning study's setting (rounds 2-16): the v1 world, a cpu-preset dataset of 1,000
# scripted train-object episodes (the SRL data and every RL run's replay prefill) and 100
# test-object episodes for the SRL probes; one robot per RL run, driven inline with its
# learner on one core; each actor evaluated on paired test bins (eval_seed) beside the scripts
# and the expert on the same bins.
dataset: {episodes: 1000, seed: 0, workers: 2, world: {world_version: v1}}
probe: {episodes: 100, seed: 1}
rl_backend: inline
prefill: true
eval_seed: 8
eval_episodes: 600
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 10.0, bc_filter: false, checkpoint_every: 2000,
     log_every: 250, steps: 30000, batch_norm: false, truth_standardize: true}
levels: [L3]
seeds: [0, 1]
models:
  - {label: truth_bc10nobn, model: truth, rl: {truth_standardize: false}}
  - {label: truth_bc10nobnstd, model: truth}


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
