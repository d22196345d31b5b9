name: round30
title: "Round 30: round 29 with the turned episodes' successes cloned (bc_turned), v4"
# Round 29 (round 27 with a quarter of the actor's own training episodes turning its wrist a
# quarter turn, yaw_turn_prob 0.25: 48.3 % on the 300 paired bins at seed 0, level with round
# 27's 48.8 %) with one thing changed: the turned episodes' rows carry the exploring mark
# (bc_turned), so the Q-filtered BC term clones the turned episodes that succeeded beside
# the script's successes. Round 27's actor fails at the walls, where its yaw opens the
# fingers towards the wall (docs/results.md); round 29's turns showed the critic the other
# grasp axis there, but the actor's yaw did not follow: a deterministic policy gradient
# follows Q's slope at the actor's own yaw, and the turned yaw lies a quarter turn away. The
# BC term is the part of the actor's loss that can move it that far, where the critic rates
# the turned action above the actor's own. No expert anywhere; everything else is round 29's:
# the 60-number truth-scene state, no prefill, the script exploring over the first 3k
# updates; the final actor on the same 300 paired test bins of seed 7, beside both scripts
# and the expert, paired with rounds 27 and 29.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000, yaw_turn_prob: 0.25,
     bc_turned: true}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-turnbc, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
