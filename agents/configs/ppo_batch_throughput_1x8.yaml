# ppo_batch (or mappo_batch) for throughput, the second candidate: the pipelined rollout, one epoch
# of 8 minibatches with the hidden layers' matrix products in bfloat16 (half the default 4 x 4's
# gradient steps, a quarter of its arithmetic), 64 copies x 16 steps a rollout (8,192 samples an
# update, as the defaults' 32 x 32) at a learning rate of 4e-3.
# Chosen AFTER ppo_batch_throughput.yaml's scored run had come out far below the defaults
# (-0.111), on paper-voice-v1's TRAINING layouts only (pool_ablation, 3 held-back pool layouts,
# seed 0, 480 episodes): 0.562 against the defaults' 0.570 there, the closest of seven one- and
# two-epoch candidates (docs/learners/batched-ppo.md lists them); so its held-out comparison is the
# second one of this search, not a blind first.
# Scored on the standard split (12 held-out layouts x seeds 0-2, 480 episodes, 1,008,000 UAV
# transitions a seed): 0.575 against the defaults' 0.603, paired -0.027 [95% CI -0.037, -0.017],
# ahead on 5 of 36: a little below the defaults per transition; per second of training ahead of
# them on the loaded machine (0.575 after 39-46 s at load 12-13; the defaults, at load 9-10, 0.40
# after 30-38 s and 0.56-0.60 after 61-73 s). `uavrl bench --learners` times it beside the
# defaults and ppo_batch_throughput.yaml.
# Scored once more, unchanged, on seeds 3-5 of the same split (a clean test: no choice saw them):
# 0.581 against the defaults' 0.607, -0.025 [two-level 95% CI -0.041, -0.009], ahead on 8 of 36;
# so below the defaults per transition on fresh seeds too (docs/learners/batched-ppo.md).
pipeline: true
precision: bf16
n_envs: 64
rollout_steps: 16
update_epochs: 1
minibatches: 8
learning_rate: 0.004
