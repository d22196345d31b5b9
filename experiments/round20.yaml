name: round20
title: "Round 20: truth-scene D4PG in v3 with wider exploration, 3-step returns and 4 updates a transition"
# Round 17 (truth-scene, 43.7 % on 300 bins; its actor closes no nearer the target's top-view
# centre than the script, docs/results.md) with the exploration and the learner widened:
# - the actor's Gaussian noise σ 0.15 in action units (2.9 cm in x and y, 13.5° of yaw), not
#   0.05 (0.95 cm), so that the robot tries closes farther from the script's;
# - 3-step returns (the episode's one reward reaches the first steps sooner);
# - 4 learner updates a transition, 24k updates over ~6,000 transitions (round 17: 6k over
#   ~7,000), the script's share decaying over the same ~3,000 transitions as round 17.
# Two arms differ in one thing: `wide` keeps round 17's Q-filtered BC on the script's rows,
# `wide-nobc` has no BC term. No prefill, no expert anywhere; one robot inline on one core;
# the final actor on the 300 paired test bins of seed 7, beside the scripts and the expert.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: inline
eval_seed: 7
eval_episodes: 300
rl: {robots: 1, learner_threads: 1, warmup: 1000, updates_per_transition: 4.0,
     scripted_horizon: 12000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, noise_sigma: 0.15, n_step: 3,
     checkpoint_every: 2000, log_every: 1000, eval_every_attempts: 100,
     eval_trials: 5, steps: 24000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: wide, model: truth-scene}
  - {label: wide-nobc, model: truth-scene, rl: {bc_weight: 0.0}}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1}
    eval_episodes: 4
