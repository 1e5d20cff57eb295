# mappo_batch_fine (mappo_batch on the finer ego_fine observation) as a residual policy on the
# circle centres' rule: centre_prior 3 adds 3 to the logit of the move the circle centres would
# make, read from the observation (towards the area's centre; within 0.02 area radii of it down to
# the lowest level, then hover), so the untrained greedy policy flies to the area centres and
# hovers there, and the network leaves that rule only where it learns a margin above 3
# (agents/ppo_batch.py). The value 3 was set before any run (a sampled action then follows the
# rule with probability about e^3 / (e^3 + 6) = 0.77 at the start).
# Picked on generalize-v1's training pool only (python -m uavrl.experiments.pool_ablation
# --task generalize-v1 --validation 4 --seed 0: trained on 15 pool layouts, scored on the 4 held
# back, 47 48 54 56, where the circle centres cover 0.700; the pages
# docs/learners/pool-ablation-generalize-v1-mappo_batch_centre*.md), mean minus the circle
# centres at the last point: untrained -0.010; ent_coef 0.01, learning_rate 1e-3 (the defaults)
# -0.022 at 2,304,000 UAV transitions (-0.005 to -0.025 along the way); ent_coef 0 with
# learning_rate 3e-4 -0.010 at 1,152,000 (the greedy policy unchanged); ent_coef 0 with
# reward_mix 0.5 -0.008 at 1,152,000: this file. None was above the circle centres there.
# Later probes against this file on the same pool split, 480 episodes, minus the circle centres at
# 384,000 / 768,000 / 1,152,000 UAV transitions (pages pool-ablation-generalize-v1-mappo_batch_centre-*.md):
# this file -0.010 / -0.010 / -0.0075; centre_prior 2 -0.019 / -0.016 / -0.019; centre_prior 1
# -0.026 / -0.052 / -0.006; prior_kl 1 and prior_kl 0.1 -0.010 at every point (the untrained
# rule's score); centre_settle 0.25 -0.035 / -0.014 / -0.014, with settle_radius 0.1
# -0.061 / -0.016 / -0.015. This file had the best mean over the three points, so it stayed.
variant:
  agent: ppo_batch
  summary: "`mappo_batch_fine` as a residual policy on the circle centres' move rule (`centre_prior: 3`)."
  tuned_for: generalize-v1  # made for the new-layout-every-episode task
  params_from: mappo_batch_fine
  tuned_config: mappo_batch_centre
centre_prior: 3.0
ent_coef: 0.0
reward_mix: 0.5
