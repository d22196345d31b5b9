name: round06
title: "Round 6: the truth baseline with a stronger anchor (BC weight 10), and FM+AE with it"
# Round 6 as its job list ran it: round 3's settings with bc_weight 10, the v1 world: truth at
# 30k updates on two seeds (300 paired bins); 6b: FM+AE L3 and L0 (round 3's encoders) at
# 16k updates (the first 100 of those bins).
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
eval_episodes: 300
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 10.0, bc_filter: false, checkpoint_every: 2000,
     log_every: 250, steps: 30000}
levels: [L3]
models:
  - {label: truth, model: truth, seeds: [0, 1]}
  - {label: fm_ae, model: fm_ae, levels: [L3, L0], rl: {steps: 16000}, eval_episodes: 100}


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
