# The paper's tabular Q-learner with Table II's hyperparameters (its epsilon decay of 0.999 per
# episode) trained on 50 m cells (9 altitude levels on paper): ~5600 episodes to converge
# (docs/analysis.md). tabular_coarse's defaults are 200 m cells and a decay of 0.98.
variant:  # a named configuration: uavrl.agents.variants
  agent: tabular_coarse
  summary: "The paper's tabular Q-learner trained on 50 m cells, flown on the task's grid."
cell_m: 50.0
decay: 0.999
