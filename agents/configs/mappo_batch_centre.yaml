# mappo_batch_fine (mappo_batch on the finer ego_fine observation) as a residual policy on the
# circle centres' rule: centre_prior 3 adds 3 to the logit of the move the circle centres would
# make, read from the observation (towards the area's centre; within 0.02 area radii of it down to
# the lowest level, then hover), so the untrained greedy policy flies to the area centres and
# hovers there, and the network leaves that rule only where it learns a margin above 3
# (agents/ppo_batch.py). The value 3 was set before any run (a sampled action then follows the
# rule with probability about e^3 / (e^3 + 6) = 0.77 at the start); it was checked only on
# generalize-v1's training pool, seed 0 (python -m uavrl.experiments.pool_ablation: trained on 15
# pool layouts, scored on the 4 held back; docs/learners/generalize-centre-prior.md).
variant:
  agent: ppo_batch
  summary: "`mappo_batch_fine` as a residual policy on the circle centres' move rule (`centre_prior: 3`)."
  tuned_for: generalize-v1  # made for the new-layout-every-episode task
  params_from: mappo_batch_fine
  tuned_config: mappo_batch_centre
centre_prior: 3.0
