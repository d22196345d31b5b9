name: round26
title: "Round 26: round 23 with three times the weight on the success-filtered BC term (λ 3)"
# Round 23 (round 21 with the BC term on the script's successful episodes only: 48.7 % on the
# 300 paired bins over three seeds, +15.0 over the collected script) with one thing changed:
# the Q-filtered BC term's weight λ is 3 instead of 1. Round 23's gain over round 21 came
# from what the term clones (the script's lucky draws: its aim and yaw where they worked);
# a larger weight pulls the actor harder toward those draws wherever the critic rates them
# above its own action. Everything else is round 23's: the 60-number truth-scene state, no
# prefill, the script exploring over the first 3k updates, no expert anywhere; the final
# actor on the same 300 paired test bins of seed 7, beside the scripts and the expert,
# paired with round 23's.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 3.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc3, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
