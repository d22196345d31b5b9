name: round29
title: "Round 29: round 27 with the actor's own episodes turning the wrist a quarter turn at random (yaw_turn_prob 0.25), v4"
# Round 27 (round 23's truth-scene D4PG in the v4 world: 48.0 and 49.7 % on the 300 paired
# bins at seeds 0 and 1, +17.5 by run over the collected script, -31.2 under the expert) with
# one thing changed: a quarter of the actor's own training episodes turn its wrist a quarter
# turn from what it asks, at every step (yaw_turn_prob 0.25; the stored transitions hold the
# turned actions). Round 27's actor is as good as the expert in the open (18 of 20 bins of the
# first 40 against 17) and fails at the walls (5 of 20 against 16), where in 14 of 20 episodes
# its yaw opens the fingers towards the wall and the expert's never does (docs/results.md,
# scripts/wall_failures.py); its Gaussian noise (sigma 0.05, 4.5 degrees) never tries the
# other grasp axis, and the script's random yaws almost never succeed there, so the BC term
# has nothing to clone. The turn shows the critic the other axis's outcome in the same states.
# Structured exploration of the yaw, no expert anywhere; everything else is round 27's: the
# 60-number truth-scene state, no prefill, the script exploring over the first 3k updates,
# BC on the script's successful episodes; the final actor on the same 300 paired test bins
# of seed 7, beside both scripts and the expert, paired with round 27's.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000, yaw_turn_prob: 0.25}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-turn, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
