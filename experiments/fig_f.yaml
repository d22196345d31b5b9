name: fig_f
title: "Fig. 5(f): interleaved SRL+RL and pure RL against the frozen encoder (FM+AE, L3)"
models: [fm_ae]
levels: [L3]
algos: [d4pg]
variants: [frozen, interleaved, pure]
seeds: [0, 1]
paper_ordering: "interleaved and pure fail completely; frozen (the positive control) learns."

# How each stage is sized at each scale (merged over the stage presets of that name).
scales:
  tiny:             # the smoke test: every stage runs, nothing is learned
    seeds: [0]
    dataset: {episodes: 8, workers: 2}
    srl: {steps: 30}
    rl: {steps: 20, warmup: 64, batch_size: 16}   # the pixel learners' updates cost seconds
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
