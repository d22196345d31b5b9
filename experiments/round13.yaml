name: round13
title: "Round 13: L0 at the cpu network size, and round 12's runs trained on to 24k updates"
# Round 13 as its job list ran it: FM+AE L0 at the cpu size (3,000 steps, probed with the probe
# fit on its own split and on the train set) with round 12's RL settings, 16k updates; every
# round-12 run trained on from 16k to 24k updates from a copy (extends), so the 16k runs and
# their evaluations stay; 600 paired bins of seed 7.
# The learning study's setting (rounds 2-16): the v1 world, a cpu-preset dataset of 1,000
# scripted train-object episodes (the SRL data and every RL run's replay prefill) and 100
# test-object episodes for the SRL probes; one robot per RL run, driven inline with its
# learner on one core; each actor evaluated on paired test bins (eval_seed) beside the scripts
# and the expert on the same bins.
dataset: {episodes: 1000, seed: 0, workers: 2, world: {world_version: v1}}
probe: {episodes: 100, seed: 1, fit: [own, train]}
rl_backend: inline
prefill: true
eval_seed: 7
eval_episodes: 600
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 10.0, bc_filter: false, batch_norm: false,
     checkpoint_every: 2000, log_every: 250, steps: 16000}
models:
  - {label: fm_aecpu, model: fm_ae, levels: [L0], srl: {network: cpu, checkpoint_every: 250, log_every: 50}}
  - {label: fm_aecpu_24k, model: fm_ae, levels: [L3], srl: {network: cpu, checkpoint_every: 250, log_every: 50}, seeds: [0, 1],
     rl: {steps: 24000}, extends: 16000, scales: {tiny: {extends: 30}}}
  - {label: fm_ae_24k, model: fm_ae, levels: [L0], rl: {steps: 24000}, extends: 16000,
     scales: {tiny: {extends: 30}}}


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
