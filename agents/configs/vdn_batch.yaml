# dqn_batch with the summed joint value: VDN on the batch, trained on the team reward.
variant:  # a named configuration: uavrl.agents.variants
  agent: dqn_batch
  summary: "`dqn_batch` with the summed joint value (`mixer: vdn`), VDN on the batch."
mixer: vdn
