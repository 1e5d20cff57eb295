# ppo_batch on the dynamic tasks (mobile, aftershock, disaster): its defaults, with the training
# reward shifted by +1 per UAV and step, so each UAV's reward is min(1, M_n / M_total_n) and an
# episode's return over N x horizon is the service_time metric (the paper's r_n = that - 1 is never
# positive, which pays a learner to end its episode early by spending the battery).
# Not a tuning study: one choice made from what the metric is, no search over values.
reward_offset: 1.0
