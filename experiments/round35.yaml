name: round35
title: "Round 35: round 34 with a layer-normalised critic (four updates per transition), v4"
# Round 34 (round 27 with four learner updates per transition, 48k updates on ~13k
# transitions) fell to 15.0 %, 34 points under round 27, and its training success fell from
# 0.42 to ~0.2 as the updates piled up on a small replay: the reading is a plain critic that
# over-fits what it has. The remedy sample-efficient off-policy RL uses for exactly this
# (RLPD, Ball et al. 2023; DroQ, Hiraoka et al. 2022) is a LayerNorm after every hidden
# layer of the critic, which bounds the values it can extrapolate to. Here that is the one
# change: critic_layer_norm true (batch_norm stays off, as in rounds 27-34), the actor as it
# was. If the reading holds, the high update ratio stops hurting, and may help. No expert
# anywhere; the script (sigma 0.05) explores as in round 34; BC weight 1 on the script's
# successes, Q-filtered. The final actor on the same 300 paired test bins of seed 7.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 4.0,
     scripted_horizon: 12000, bc_weight: 1.0, bc_filter: true, bc_source: scripted-success,
     batch_norm: false, critic_layer_norm: true, checkpoint_every: 2000, log_every: 1000,
     eval_every_attempts: 100, eval_trials: 5, steps: 48000, snapshot_every: 16000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-scene-utd4-ln, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 120, warmup: 64, scripted_horizon: 80, checkpoint_every: 60, log_every: 40,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 60}
    eval_episodes: 4
    curve_episodes: 2
