name: round25
title: "Round 25: round 23 with the script exploring over all 12k updates (scripted_horizon 12k)"
# Round 23 (round 21 with the BC term on the script's successful episodes only: 48.7 % on the
# 300 paired bins over three seeds, +15.0 over the collected script) with one thing changed:
# the script's exploring probability decays from 1 to 0.05 over all 12k updates instead of
# the first 3k (scripted_horizon 12000). Round 23's seeds 1 and 2 are flat from 4k updates,
# when the script has stopped exploring and its set of successful episodes, the only rows the
# BC term clones, stops growing; round 24 showed that cloning the actor's own successes
# instead costs 10 points. Here the script keeps adding successes for the whole run (about
# half of all episodes are scripted instead of a quarter of the first 3k updates' share), at
# the price of fewer episodes of the actor's own. Everything else is round 23's: the
# 60-number truth-scene state, no prefill, no expert anywhere; the final actor on the same
# 300 paired test bins of seed 7, beside the scripts and the expert, paired with round 23's.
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
