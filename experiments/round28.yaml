name: round28
title: "Round 28: round 27 with the script exploring over all 12k updates (scripted_horizon 12k), v4"
# Round 27 (round 23's truth-scene D4PG in the v4 world: 48.0 % on the 300 paired bins at
# seed 0, +16.7 over the collected script, -32.0 under the expert) with one thing changed: the
# collected script's (sigma 0.05) exploring probability decays from 1 to 0.05 over all 12k
# updates instead of the first 3k (scripted_horizon 12000). The Q-filtered BC term clones the
# script's successful episodes only, and that set stops growing once the script stops
# exploring (round 23's seeds 1 and 2, in v3, were flat from 4k updates); here the script
# keeps adding successes for the whole run (about half of all episodes instead of an eighth),
# at the price of fewer episodes of the actor's own. Everything else is round 27's: the
# 60-number truth-scene state, no prefill, no expert anywhere; the final actor on the same 300
# paired test bins of seed 7, beside both scripts and the expert, paired with round 27's.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 12000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sh12k, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 60, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
