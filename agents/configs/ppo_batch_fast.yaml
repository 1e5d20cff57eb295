# ppo_batch (or mappo_batch) with bfloat16 matrix products in training: the update and the
# rollout's network calls run their hidden layers under bfloat16 autocast (the output layers and
# the greedy policy stay float32). The update is bound by its float32 matrix products; on the AMD
# EPYC it was measured on, oneDNN's bfloat16 kernels run them about 4x faster than MKL's float32.
# The fastest configuration measured to learn as well as the defaults: on paper-voice-v1 layouts
# 1002-1007 x seeds 0, 1 (320 episodes, trained on each layout) its paired difference to the
# defaults was +0.030 [95% CI +0.007, +0.050] (ahead on 9 of 12); 2 epochs of 8 minibatches on top
# of it was -0.016 [-0.054, +0.021] (ahead on 4 of 12), so the update keeps its 4 x 4
# (docs/learners/batched-ppo.md). mappo_batch@ppo_batch_fast.yaml on layouts 1002-1004 x seeds 0, 1:
# +0.015 [-0.010, +0.043] against mappo_batch (6 pairs, level). Not a tuning study. `uavrl bench --learners` times it.
precision: bf16
