# cem_placement flying to the search's mean rather than its best candidate: on a task with a new
# layout every episode the best candidate is the one that met the easiest layout.
variant:  # a named configuration: uavrl.agents.variants
  agent: cem_placement
  summary: "`cem_placement` that flies to the search's mean: for tasks with a new layout every episode."
  tuned_for: generalize-v1  # a configuration for that task: not in the leaderboard's default agents
act_on: mean
