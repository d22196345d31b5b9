name: round31
title: "Round 31 (uses the expert, labelled): round 27 with the privileged expert exploring in the script's place, v4"
# NOT a headline arm: it uses the expert, which issue 31 keeps out of the headline arms, and
# is run beside them, labelled as such (its label says so). The question it answers: can this
# learner hold the expert's skill at all? Round 27 (truth-scene D4PG, 48-49 % over seeds 0-1,
# the expert 80 %) explores with the collected script, whose sigma 0.05 offsets never show
# what the expert does near a wall (move the tool point away from the wall and along it).
# Here the only change is explore_policy: expert - the schedule's exploring episodes (1 ->
# 0.05 over the first 3k updates) are the expert's, with sigma 0.05 on its actions as the
# script has, and the Q-filtered BC term clones the expert's successful episodes
# (bc_source: scripted-success clones the exploring policy's successes). Same 60-number
# truth-scene state, no prefill, 12k updates, the final actor on the 300 paired test bins
# of seed 7, paired with round 27's. If it reaches the expert, round 27's gap is what the
# script shows it; if it stays near round 27, the learner cannot hold the skill from this
# state and these updates.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     explore_policy: expert,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: expert-explores-truth-scene, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
