# ppo_batch with the centralised critic: MAPPO's value function over the joint state.
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo_batch
  summary: "`ppo_batch` with the centralised critic (`critic: central`), MAPPO on the batch."
critic: central
