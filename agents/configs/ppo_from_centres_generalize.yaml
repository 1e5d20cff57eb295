# ppo_from_centres with the hyperparameters tuned for generalize-v1 without the warm start
# (ppo_tuned_generalize.yaml: its header states the study).
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo_from_centres
  summary: "`ppo_tuned_generalize` (tuned on `generalize-v1`) that begins every episode at the centres."
  tuned_for: generalize-v1  # not in the leaderboard's default agents
  params_from: ppo_tuned_generalize
