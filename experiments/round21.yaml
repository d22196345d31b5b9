name: round21
title: "Round 21: truth-scene D4PG in v3 with two robots (twice the transitions of round 17 in the same hour)"
# Round 17 (truth-scene, 43.7 % on 300 bins at seed 0, one robot inline: ~7,000 transitions
# in 6k updates) with one thing changed: two robots, each in its own process, feed the
# learner, so that the same hour gives about twice the transitions, and 12k updates keep
# round 17's one update a transition. Round 17's "what remains untried" (docs/results.md):
# more transitions. Everything else is round 17's: the 60-number truth-scene state, no
# prefill and no expert anywhere, the collected script (σ 0.05) exploring with a probability
# that decays from 1 to 0.05 over the first 3k updates, the Q-filtered BC term on its rows;
# the final actor on the 300 paired test bins of seed 7, beside the scripts and the expert.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-2r, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1}
    eval_episodes: 4
