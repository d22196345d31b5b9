name: round01
title: "Round 1 (issues 5-6, legacy world): FM+AE and beta-VAE probes at L0 and L3; D4PG on FM+AE L3"
# What the round ran (docs/log/results-rounds-1-16.md, "The experiment (issues 5 and 6)"):
# a 240-episode cpu dataset of the legacy world, 48 test-object episodes for the probes;
# FM+AE and beta-VAE trained 1,500 steps at L3 and L0 (the cpu SRL preset) and probed; D4PG
# on the frozen FM+AE L3 encoder with 2 robots (processes), 6,000 updates, no prefill, the
# scripted probability decaying over 4,500 updates; 100 test episodes of seed 0.
dataset: {episodes: 240, seed: 0, workers: 2, world: {world_version: legacy}}
probe: {episodes: 48, seed: 1}
prefill: false
eval_episodes: 100
eval_seed: 0
srl: {steps: 1500}
rl: {steps: 6000, scripted_horizon: 4500}
levels: [L3]
models:
  - {label: fm_ae, model: fm_ae}
  - {label: fm_ae, model: fm_ae, levels: [L0], train: srl}
  - {label: beta_vae, model: beta_vae, levels: [L3, L0], train: srl}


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
