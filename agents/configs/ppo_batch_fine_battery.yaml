# ppo_batch on a dynamic task with the rotary-wing battery and re-clustering aftershocks
# (disaster-v4): the battery file (ppo_batch_battery.yaml: reward_offset 1, so the training return
# is the service_time metric; hold: move, the actor never holding still) on the finer observation
# `ego_fine` (the ego features, the centroids of the UAV's own, served and unserved UEs, a coarse
# map of the UEs it serves and a fine 8 x 8 map of 100 m cells on paper), so a UAV sees which of
# its own UEs it leaves behind when the partition changes under it.
# Probe behind the choice, on disaster-v4's training layouts 2, 3, 5 and 6 only (seed 0, one
# greedy episode each, 120 pool episodes, `python -m uavrl.experiments.dynamic_probe --task
# disaster-v4 --layouts 4 --agent ppo_batch@ppo_batch_battery -p observation=ego_fine --episodes
# 120`): 0.420 against planner_static's 0.349 and the circle centres' 0.410 (ahead of
# planner_static on 4 of 4). Not a tuning study: no search over values.
reward_offset: 1.0
hold: move
observation: ego_fine
