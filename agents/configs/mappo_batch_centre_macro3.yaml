# mappo_batch_centre (the residual on the circle centres' rule, centre_prior 3) with stride-3 moves
# (macro_stride: 3, a stride-3 twin of each one-node move flown as 3 engine steps), for
# generalize-v2 (6 UAVs, a new layout every episode). The value 3 was set before any run: on
# generalize-v2's training pool ±3-node moves from the circle centres climb from 0.679 to 0.812
# normalised, one-node moves to 0.720 (docs/learners/placement-ascent-generalize-v2.md).
# Picked on generalize-v2's training pool only (python -m uavrl.experiments.pool_ablation --task
# generalize-v2 --validation 8 --seed 0 --episodes 480 --eval-every 160: trained on pool layouts
# 0-91, scored on the 8 held back, 92-99, where the circle centres cover 0.5525; pages
# docs/learners/pool-ablation-generalize-v2-mappo_batch_centre*.md), minus the circle centres at
# 288,000 / 576,000 / 864,000 UAV transitions: mappo_batch_centre -0.021 / -0.015 / -0.015;
# reward: difference -0.052 / -0.024 / -0.043; shaping 1 -0.054 / -0.015 / -0.015; centre_settle
# 0.25 -0.053 / -0.028 / -0.033; this file -0.015 / -0.015 / -0.015 (the untrained rule's greedy
# score at every point). The pick rule, fixed after the first three probes' curves (shaping's
# first point only) and before the last two ran: the best mean over the three points. None was
# above the circle centres there. On generalize-v1's pool (--validation 4) this file gave -0.010 at
# all three points, below mappo_batch_centre's mean there (-0.009), so it was not picked there.
# Scored once (python -m uavrl.experiments.learner_results --task generalize-v2 --split standard
# --agent ppo_batch@mappo_batch_centre_macro3 --baseline circle --seeds 0,1,2 --episodes 480
# --eval-every 240 --untrained; docs/learners/generalize-v2-standard-mappo_batch_centre_macro3.md):
# 0.500 against the circle centres' 0.534 on 12 held-out layouts x 3 seeds, -0.034 [-0.049, -0.021]
# (two-level [-0.050, -0.020]), ahead on 2 of 36: below. Untrained 0.528 (-0.006); trained minus
# untrained -0.028 [-0.043, -0.015]: seeds 1 and 2 kept the rule exactly, seed 0 left it and fell
# to 0.446. Shipped as the measured pick, not as a learner that beats the rule.
variant:
  agent: ppo_batch
  summary: "`mappo_batch_centre` with stride-3 moves (`macro_stride: 3`)."
  tuned_for: generalize-v2  # picked on its training pool
  params_from: mappo_batch_centre
  tuned_config: mappo_batch_centre_macro3
macro_stride: 3
