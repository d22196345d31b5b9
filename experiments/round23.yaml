name: round23
title: "Round 23: round 21 cloning only the script's successful episodes (success-filtered BC)"
# Round 21 (truth-scene D4PG in v3, two robots in processes, 12k updates, 43.0 % on 300 bins at
# seed 0, as round 17's one robot and 6k updates: twice the transitions bought nothing) with
# one thing changed: the Q-filtered BC term clones only the rows of scripted episodes that
# succeeded (bc_source: scripted-success) instead of every scripted row. Round 17's actor aims
# no better than the script it clones (docs/results.md): cloning the script's failures as
# much as its successes pulls the actor to the script's own mean. The script draws its yaw
# and descent at random, so its successes are the draws that suited the object; cloning only
# them is success-filtered imitation of a weak policy, with no expert anywhere. Everything
# else is round 21's: the 60-number truth-scene state, no prefill, the collected script
# (σ 0.05) exploring with a probability that decays from 1 to 0.05 over the first 3k updates;
# the final actor on the same 300 paired test bins of seed 7, beside the scripts and the
# expert, paired with round 21's.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
