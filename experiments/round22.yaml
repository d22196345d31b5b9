name: round22
title: "Round 22: round 21's truth-scene D4PG trained on from 12k to 24k updates (two robots), with snapshots"
# Round 21 (two robots in processes, 12k updates, ~13,000 transitions in ~31 min) trained on
# from a copy of its finished run (extends: 12000) to 24k updates and ~26,000 transitions, so
# that round 21's run and evaluation stay and the pair says what twice the transitions buy.
# Everything else is round 21's (round 17's with two robots): the 60-number truth-scene state,
# no prefill and no expert anywhere, the collected script (σ 0.05) exploring with a
# probability that decays from 1 to 0.05 over the first 3k updates (so at 0.05 throughout the
# extension), the Q-filtered BC term on its rows; the final actor on the 300 paired test bins
# of seed 7, beside the scripts and the expert. The extension keeps the learner's weights
# every 4k updates, each played on the first 100 of those bins (the learning curve).
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 24000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
extends: 12000
models:
  - {label: truth-scene-2r-24k, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 20}
    extends: 30
    eval_episodes: 4
    curve_episodes: 2
