name: round33
title: "Round 33 (uses the expert, labelled): the learner's own ceiling - the expert plays half of every stage's episodes and is cloned hard, v4"
# NOT a headline arm: it uses the expert, which issue 31 keeps out of the headline arms, and
# is run beside them, labelled as such. The question it answers: is the truth arms' ~50 %
# (rounds 27-32, the expert 80 %) what this learner, this 60-number state and 12k updates can
# hold at all, even when the expert's skill is given to it as plainly as it can be? Round 31
# (the expert exploring over the first 3k updates, its successes cloned at BC weight 1,
# Q-filtered) stayed at 48.3 %. Here, three changes on round 31, all towards imitation:
# - scripted_end 0.5: the expert keeps playing half the episodes after the first 3k updates,
#   so its successes stay in the replay and in every batch's clone term to the end;
# - bc_weight 10: the clone weighs as much as Q's slope (round 32's weight);
# - bc_filter false: every expert success is cloned, not only where the critic rates it
#   above the actor's own action.
# Same truth-scene state, no prefill, 12k updates, the final actor noise-free on the 300
# paired test bins of seed 7. Near the expert (>= 65 %): the headline arms' gap is what they
# are shown, and a stronger teacher than the script would close it. Near 50 %: the learner
# itself (its state, network or budget) is the ceiling.
prefill: false
rl_backend: process
eval_seed: 7
eval_episodes: 300
curve_episodes: 100
rl: {robots: 2, learner_threads: 1, warmup: 1000, updates_per_transition: 1.0,
     scripted_horizon: 3000, scripted_end: 0.5, bc_weight: 10.0, bc_filter: false,
     bc_source: scripted-success, explore_policy: expert,
     batch_norm: false, checkpoint_every: 1000, log_every: 250, eval_every_attempts: 100,
     eval_trials: 5, steps: 12000, snapshot_every: 4000}
levels: [L3]
seeds: [0, 1, 2]
models:
  - {label: expert-half-clone-w10, model: truth-scene}

scales:
  tiny:
    seeds: [0]
    rl: {steps: 60, warmup: 64, scripted_horizon: 40, checkpoint_every: 30, log_every: 20,
         eval_every_attempts: 5, eval_trials: 1, snapshot_every: 30}
    eval_episodes: 4
    curve_episodes: 2
