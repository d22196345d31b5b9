name: fig_c
title: "Fig. 5(c): FM+AE at L0-L3 (D4PG, frozen encoder)"
models: [fm_ae]
levels: [L0, L1, L2, L3]
algos: [d4pg]
variants: [frozen]
seeds: [0, 1]
paper:
  fm_ae/L3/d4pg/frozen: 0.719
paper_ordering: "L0 fails, L1 barely improves, better with each level; L3 best at 71.9 %."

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
    eval_episodes: 300  # issue 31: every comparison on >= 300 paired bins (seed 7's first 300)
  paper:            # the paper's networks and schedule (5 robots, 300k updates)
    dataset: {episodes: 20000, workers: 16}
    eval_episodes: 100
