name: round05
title: "Round 5: can a policy beat the script once grasps hold? (firm-grip world: 12 N, friction 0.7)"
# Round 5 and 5b as their job lists ran them: round 3's
# settings in the firm-grip world (its own dataset and probes): the truth baseline at 30k
# updates on two seeds (300 paired bins), FM+AE L3 and L0 at 16k (100 bins); 5b: the truth
# baseline with bc_weight 0.2, 30k updates, two seeds (300 bins).
# The learning study's setting (rounds 2-16): the v1 world, a cpu-preset dataset of 1,000
# scripted train-object episodes (the SRL data and every RL run's replay prefill) and 100
# test-object episodes for the SRL probes; one robot per RL run, driven inline with its
# learner on one core; each actor evaluated on paired test bins (eval_seed) beside the scripts
# and the expert on the same bins.
dataset: {episodes: 1000, seed: 0, workers: 2, world: {world_version: v1, gripper_force: 12.0, finger_friction: 0.7}}
probe: {episodes: 100, seed: 1}
rl_backend: inline
prefill: true
eval_seed: 7
eval_episodes: 300
srl: {network: tiny, batch_size: 16, lr: 0.001, num_workers: 0, in_memory: true, threads: 1,
      eval_every: 500, checkpoint_every: 500, steps: 3000}
rl: {robots: 1, learner_threads: 1, warmup: 2000, updates_per_transition: 2.0,
     scripted_horizon: 10000, bc_weight: 1.0, bc_filter: false, checkpoint_every: 2000,
     log_every: 250, steps: 30000}
levels: [L3]
models:
  - {label: truth, model: truth, seeds: [0, 1]}
  - {label: fm_ae, model: fm_ae, levels: [L3, L0], rl: {steps: 16000}, eval_episodes: 100}
  - {label: truth_bc02, model: truth, seeds: [0, 1], rl: {bc_weight: 0.2}}


# How each stage is sized at each scale, over the settings above. `cpu` is what the round ran
# (the cpu presets of every stage with the settings above); `tiny` runs every stage in minutes.
scales:
  tiny:
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    probe: {episodes: 4}
    srl: {network: tiny, steps: 30}
    rl: {steps: 60, warmup: 64}
    eval_episodes: 4
