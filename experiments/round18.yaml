name: round18
title: "Round 18: D4PG on the truth-plan state (truth-scene plus its geometry in the action's units), v3"
# Round 17 (truth-scene, 43.7 % on 300 bins) with one change: the state adds the grasp plan in
# the action's own units (graspsrl.collect.truth.grasp_plan: the action values that put the
# tool over the target's top-view centre at its top, across its narrow width, and the tool's
# own action values), so aiming is an identity for the actor rather than a sum of metre-scale
# inputs. Nothing else changes: no prefill, no expert anywhere, the collected script (σ 0.05)
# explores with a probability that decays from 1 to 0.05 over 3k learner updates, Q-filtered
# BC (λ 1) on the script's rows, one robot inline, 6k updates, 300 paired test bins of seed 7.
dataset: {world: {world_version: v3}}  # measured in v3 (docs/world.md); v4 is the default now
prefill: false
rl_backend: inline
eval_seed: 7
eval_episodes: 300
rl: {robots: 1, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, bc_weight: 1.0, bc_filter: true, bc_source: scripted,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 6000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: truth-plan, model: truth-plan}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1}
    eval_episodes: 4
