# ppo_batch on mobile-v2 (survivors walking in groups to assembly points): the file that was above
# planner_static on aftershock-v2 (ppo_batch_fine_dynamic.yaml: reward_offset 1, each UAV's reward
# min(1, M_n / M_total_n); the finer observation `ego_fine`, which shows a UAV the centroids of its
# own, served and unserved UEs and a fine map around it, so it can see a group walk away).
# Not a tuning study: no search over values. One probe, on training layouts 2, 3, 5 and 6 only
# (seed 0, one greedy episode each, 480 pool episodes; `python -m uavrl.experiments.dynamic_probe
# --task mobile-v2 --layouts 4 --seed 0 --agent ppo_batch@ppo_batch_fine_mobile --episodes 480`,
# docs/learners/dynamic-probe-mobile-v2.md): 0.619 against planner_static's 0.557 and the circle
# centres' 0.578, ahead of planner_static on 4 of 4. Pick rule, fixed before the probe: score this
# file unless the probe put it below planner_static.
# Scored once (standard split, 12 held-out layouts x seeds 0-2, 480 episodes = 1.01M UAV transitions
# per seed; docs/learners/mobile-v2-ppo_batch_fine_mobile.md): 0.588 against planner_static's 0.557,
# +0.031 [+0.014, +0.047] over the 36 pairs, two-level [+0.004, +0.057], ahead on 25 of 36; the
# same policies untrained 0.313; against the circle centres (0.569) +0.019, two-level [+0.000, +0.038].
reward_offset: 1.0
observation: ego_fine
