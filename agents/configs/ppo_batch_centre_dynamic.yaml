# ppo_batch on a dynamic task without a battery to outlast (mobile-v1) as a residual policy on the
# circle centres' move rule: the dynamic tasks' finer file (ppo_batch_fine_dynamic.yaml:
# reward_offset 1, observation ego_fine) with centre_prior 3 (3 added to the logit of the move the
# circle centres would make, read from the observation: towards the area's centre, within 0.02
# area radii of it down to the lowest level, then hover; agents/ppo_batch.py) and no entropy
# bonus (ent_coef 0), which pushed the policy off the rule.
# Probes behind the choice, on mobile-v1's training layouts 2, 3, 5, 6, 7, 9, 10, 18, 19, 20 only
# (seed 0, one greedy episode each; python -m uavrl.experiments.dynamic_probe --task mobile-v1
# --layouts 10 --seed 0 --shift 0.2 --agent ppo_batch@ppo_batch_fine_dynamic --episodes E -p ...),
# final coverage against planner_static's 0.613 there (the circle centres 0.628, the rule's
# placement, the circle centres at the lowest level, 0.621):
#   centre_prior 2, ent_coef 0.01 (the default), 960 episodes: 0.584 (-0.030, ahead on 2 of 10);
#   centre_prior 3, ent_coef 0, 480 episodes: 0.620 (+0.007, ahead on 6 of 10): this file;
#   the same with the central critic and reward_mix 0.5 (mappo_batch_centre.yaml + reward_offset
#   1), 480 episodes: 0.620, every layout's score the same as this file's.
# The two 480-episode probes score the same on every layout: their greedy policies have not
# left the rule there (the scored page has the untrained point). Not a tuning study.
reward_offset: 1.0
observation: ego_fine
centre_prior: 3.0
ent_coef: 0.0
