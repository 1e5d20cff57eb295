# cem_placement scoring its candidates by service time (uavrl.engine.episode.service_time), the
# metric of the energy and disaster tasks, instead of the final coverage.
variant:  # a named configuration: uavrl.agents.variants
  agent: cem_placement
  summary: "`cem_placement` scoring candidates by service time, the metric of `energy` and `disaster`."
  tuned_for: energy-v1  # and disaster-v1; not in the leaderboard's default agents
fitness: service_time
