# The paper's tabular Q-learner with Table II's hyperparameters (its epsilon decay of 0.999 per
# episode) trained on 100 m cells (5 altitude levels on paper): ~1760 episodes to converge
# (docs/analysis.md). tabular_coarse's defaults are 200 m cells and a decay of 0.98.
variant:  # a named configuration: uavrl.agents.variants
  agent: tabular_coarse
  summary: "The paper's tabular Q-learner (Table II) trained on 100 m cells, flown on the task's grid."
cell_m: 100.0
decay: 0.999
