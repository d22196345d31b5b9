name: round04
title: "Round 4: a lighter BC weight (0.2), and the L3 encoder trained on to 6,000 steps"
# The learning script's round-4 jobs (RL_STEPS=16000): round 3 with bc_weight 0.2 on truth
# and FM+AE L3, and round 3's settings on the FM+AE L3 encoder trained to 6,000 steps (an SRL
# run resumed from 3,000 equals one trained straight to 6,000); 100 paired test bins.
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
eval_episodes: 100
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 1.0, bc_filter: false, checkpoint_every: 2000,
     log_every: 250, steps: 16000}
levels: [L3]
models:
  - {label: truth_bc02, model: truth, rl: {bc_weight: 0.2}}
  - {label: fm_ae_bc02, model: fm_ae, rl: {bc_weight: 0.2}}
  - {label: fm_ae_6k, model: fm_ae, srl: {steps: 6000}, seeds: [0, 1]}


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
