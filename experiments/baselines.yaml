name: baselines
title: "Baselines: ground-truth state and a random frozen encoder (D4PG, L3), scripted policies"
models: [truth, random]
levels: [L3]
algos: [d4pg]
variants: [frozen]
seeds: [0, 1]
paper_ordering: "not in the paper: truth bounds what RL can do with a perfect state; random bounds it from below."

# How each stage is sized at each scale (merged over the stage presets of that name).
scales:
  tiny:             # the smoke test: every stage runs, nothing is learned
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    srl: {steps: 30}
    rl: {steps: 60, warmup: 64}
    eval_episodes: 4
  cpu:              # ≤ 60 min per cell on a 2-core machine (docs/results.md, issue 10)
    dataset: {episodes: 1000, workers: 2}
    srl: {network: tiny, steps: 3000, batch_size: 16, lr: 0.001, in_memory: true, threads: 1}
    rl: {steps: 16000, robots: 1, warmup: 2000, updates_per_transition: 2.0,
         scripted_horizon: 10000, bc_weight: 1.0, bc_filter: false, checkpoint_every: 2000,
         log_every: 250}
    eval_episodes: 100
  paper:            # the paper's networks and schedule (5 robots, 300k updates)
    dataset: {episodes: 20000, workers: 16}
    eval_episodes: 100
