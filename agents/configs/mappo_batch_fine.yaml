# mappo_batch (ppo_batch with the centralised critic) on the finer observation `ego_fine`
# (uavrl.engine.ego_fine: the ego features, the centroids of the UAV's own, served and unserved
# UEs, a coarse map of the UEs it serves and a fine 8 x 8 map of 100 m cells on paper), its other
# parameters the defaults. Chosen in a short ablation on paper-voice-v1's standard training pool
# (trained on layouts 2-10, scored on held-back pool layouts 18, 19, 20; seed 0, 240 episodes,
# 504,000 UAV transitions, mean coverage over the 3 layouts): ego_fine 0.602, ego_fine with
# reward: difference 0.535, the defaults (ego) 0.495; the circle centres 0.617 there
# (docs/learners/batched-ppo.md). One seed, one budget, 3 layouts: not a tuning study.
variant:
  agent: ppo_batch
  summary: "`mappo_batch` on the finer `ego_fine` observation (294 features)."
  tuned_for: paper-voice-v1  # chosen in an ablation on its training pool
critic: central
observation: ego_fine
