# ppo_batch (or mappo_batch) for throughput, NOT for learning: the update cut to what a 2-core
# training run at 400,000 UAV transitions/s allows (about 2.5 us of CPU per transition beside the
# rollout), and the rollout of the next iteration pipelined beside it. One epoch of 4 minibatches
# (a quarter of the default 4 x 4's gradient steps and arithmetic), the hidden layers' matrix
# products in bfloat16, the pipelined rollout (the behaviour policy one update stale, its
# log-probabilities stored: the PPO ratio stays exact). Not tuned for a score.
# It learns far worse than the defaults, per transition and per second of wall-clock: on
# paper-voice-v1's standard split (12 held-out layouts x seeds 0-2, 480 episodes, 1,008,000 UAV
# transitions) 0.365 against the defaults' 0.602, paired -0.237 [95% CI -0.263, -0.212], ahead on
# 0 of 36; in 62 s of training against the defaults' 0.562 after 58 s (docs/learners/batched-ppo.md).
# `uavrl bench --learners` times it beside the defaults.
pipeline: true
precision: bf16
update_epochs: 1
minibatches: 4
