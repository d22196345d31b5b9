name: round36
title: "Round 36: round 27 with a layer-normalised critic (one update per transition), v4"
# Round 35 (round 34's four updates per transition with a LayerNorm critic) reached 28.0 %,
# 13 points over round 34 (15.0 %) but 21 under round 27 (49.2 %): the normalised critic
# takes back part of what the high update ratio lost, not all of it. Here it is tried where
# round 27 stands, at one update per transition: round 27's configuration with the one change
# critic_layer_norm true (batch_norm stays off, the actor as it was). No expert anywhere; the
# collected script (sigma 0.05) explores over the first 3k updates; BC weight 1 on the
# script's successes, Q-filtered. The final actor on the same 300 paired test bins of seed 7,
# paired with round 27.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, critic_layer_norm: true, checkpoint_every: 1000, log_every: 250,
     eval_every_attempts: 100, eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-sbc-ln, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
