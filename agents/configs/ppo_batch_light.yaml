# ppo_batch with a lighter update (hidden 32, one epoch over two minibatches): the configuration
# `uavrl bench --learners` times as the fastest rate the engine lets a PPO learner reach
# (experiments/bench_learners.py THROUGHPUT_PARAMS); not tuned for a score.
hidden: 32
update_epochs: 1
minibatches: 2
