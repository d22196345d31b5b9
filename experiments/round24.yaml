name: round24
title: "Round 24: round 23 cloning every successful episode, the actor's own included (self-imitation)"
# Round 23 (round 21 with the BC term on the script's successful episodes only: 51.3 % on the
# 300 paired bins at seed 0, +8.3 over round 21) with one thing changed: the Q-filtered BC
# term clones the rows of every episode that succeeded, the actor's own included
# (bc_source: success; Oh et al. 2018's self-imitation). Round 23 clones the script's
# successes only, and the script stops exploring after the first 3k updates (its probability
# decays to 0.05), so from there on the BC set stops growing while the actor's own successful
# grasps, better aimed than the script's, are never copied. Everything else is round 23's:
# the 60-number truth-scene state, no prefill, no expert anywhere; the final actor on the same
# 300 paired test bins of seed 7, beside the scripts and the expert, paired with round 23's.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sil, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
