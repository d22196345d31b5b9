name: round34
title: "Round 34: round 27 with four learner updates per transition (48k updates on the same ~13k transitions), v4"
# Round 27 (truth-scene D4PG, 49.2 % over seeds 0-2 on the 300 paired bins) takes one update
# per transition: 12k updates on ~13k online transitions, and its snapshots are flat from 4k
# updates on. Rounds 28-33 changed what it is shown (the script longer, wrist turns, BC
# weight 10, the expert) and none moved it. Here the one change is how much it learns from
# what it has: updates_per_transition 4 (the high replay ratio of sample-efficient off-policy
# RL), so 48k updates on about the same transitions. The schedules that count learner updates
# scale with it, so that they mean the same transitions: the script (sigma 0.05) explores
# over the first 12k updates (~3k transitions, round 27's 3k updates), and snapshots are kept
# every 16k. No expert anywhere; BC weight 1 on the script's successes, Q-filtered, as in
# round 27. The final actor on the same 300 paired test bins of seed 7, paired with round 27.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 4.0,
     scripted_horizon: 12000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 2000, log_every: 1000, eval_every_attempts: 100,
     eval_trials: 5, steps: 48000, snapshot_every: 16000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-utd4, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 120, warmup: 64, scripted_horizon: 80, checkpoint_every: 60, log_every: 40,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 60}
    eval_episodes: 4
    curve_episodes: 2
