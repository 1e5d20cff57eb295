# ppo_batch (or mappo_batch) for throughput: the pipelined rollout (the next rollout on a second
# thread beside the update, the behaviour policy one update stale, its log-probabilities stored so
# the PPO ratio stays exact), one epoch of 4 minibatches with the hidden layers' matrix products in
# bfloat16 (a quarter of the default 4 x 4's gradient steps), and 64 copies x 16 steps a rollout
# (8,192 samples an update, as the defaults' 32 x 32) at a learning rate of 3e-3.
# Chosen on paper-voice-v1's TRAINING layouts only (pool_ablation, 3 held-back pool layouts, seed
# 0, 240 episodes), the best of four one- and two-epoch candidates there: 0.455 against the
# defaults' 0.448 (1 x 8 at 2e-3: 0.448; 2 x 4 at 2e-3, 64 x 32: 0.412; 2 x 4 at 2e-3: 0.417).
# Scored once on the standard split (12 held-out layouts x seeds 0-2, 480 episodes, 1,008,000 UAV
# transitions a seed): 0.491 against the defaults' 0.603, paired -0.111 [95% CI -0.125, -0.098],
# ahead on 0 of 36: it learns far worse than the defaults, though better than this file's previous
# content (1 x 4 bfloat16 at 1e-3, 64 x 32: 0.365, -0.237). It plateaus after 160 episodes
# (0.43 / 0.45 / 0.49), where the defaults go on to 0.60 (docs/learners/batched-ppo.md).
# The closer second candidate, chosen after this result: ppo_batch_throughput_1x8.yaml (-0.027).
# `uavrl bench --learners` times it beside the defaults, the simulator alone and SB3 PPO.
pipeline: true
precision: bf16
n_envs: 64
rollout_steps: 16
update_epochs: 1
minibatches: 4
learning_rate: 0.003
