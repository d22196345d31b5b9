name: round19
title: "Round 19: FM+AE L3 and L0 D4PG in the v3 world, panel (c)'s cpu runs on 300 paired bins"
# The headline image arms of issue 31 on fresh bins: panel (c)'s cpu-scale cells (fig_c.yaml:
# the same dataset, SRL and RL configs, so the same artifacts under the same --root: a run
# trained for one is not trained again for the other), evaluated on 300 paired test bins of
# seed 7 (the calibration's bins 0-299) beside the scripts and the expert on the same bins.
# Round 19p evaluates the same runs under the paper's protocol.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
models:
  - {label: fm_ae, model: fm_ae}
  # the reference a learned representation must beat: the same D4PG on an untrained encoder
  # of the same (tiny) network, L3, one seed
  - {label: random, model: random, srl: {network: tiny}, levels: [L3], seeds: [0]}
levels: [L3, L0]
algos: [d4pg]
variants: [frozen]
seeds: [0, 1, 2]
eval_seed: 7
eval_episodes: 300

scales:
  tiny:
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    srl: {steps: 30}
    rl: {steps: 60, warmup: 64}
    eval_episodes: 4
  cpu:
    dataset: {episodes: 1000, workers: 2}
    srl: {network: tiny, steps: 3000, batch_size: 16, lr: 0.001, in_memory: true, threads: 1}
    rl: {steps: 16000, robots: 1, warmup: 2000, updates_per_transition: 2.0,
         scripted_horizon: 10000, bc_weight: 1.0, bc_filter: false, checkpoint_every: 2000,
         log_every: 250}
