# ppo_batch on the dynamic tasks without a battery to outlast (aftershock-v2, mobile-v1): the dynamic
# tasks' file (ppo_batch_dynamic.yaml: reward_offset 1, each UAV's reward min(1, M_n / M_total_n))
# on the finer observation `ego_fine` (the ego features, the centroids of the UAV's own, served and
# unserved UEs, a coarse map of the UEs it serves and a fine 8 x 8 map of 100 m cells on paper):
# the `ego` map lacked the UEs a UAV serves itself, so a UAV moving towards unserved UEs could not
# see which of its served ones it left behind (docs/dynamics.md, mobile-v1).
# Not a tuning study: no search over values.
reward_offset: 1.0
observation: ego_fine
