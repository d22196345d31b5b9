name: round32
title: "Round 32: round 27 with ten times the BC weight (bc_weight 10), v4"
# Round 27 (truth-scene D4PG, 49.2 % over seeds 0-2 on the 300 paired bins, +17.9 over the
# collected script by run, -30.8 under the expert) with one thing changed: the Q-filtered BC
# term on the script's successful episodes weighs 10 instead of 1. At 1, a 2 cm miss (0.1 in
# action units, the workspace being 19 cm a half side) costs the actor 0.01 in its loss,
# beside a -Q term of order 1: the clone barely pins where the tool goes down, and the
# actor's placement is whatever Q's slope gives. At 10 the script's successful placements
# weigh as much as Q's slope. Still no expert anywhere: the script (sigma 0.05) explores over
# the first 3k updates and only its successes are cloned, where the critic rates them above
# the actor's own action. Everything else is round 27's; the final actor on the same 300
# paired test bins of seed 7, paired with round 27's.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 10.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc-w10, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
