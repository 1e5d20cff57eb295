# Why the paper's tabular Q-learner learns slowly at the paper's scale: the same agent (Table II)
# for 10000 episodes while the state space (grid cell) and the start (fixed deployment or a new
# random start every episode) change, and with a pessimistic initial Q. Random walk and the
# enclosing-circle baseline are the yardsticks on each scenario.
#
#   uavrl run experiments/configs/tabular_diagnosis.yaml --jobs 2
name: tabular_diagnosis
output: runs/tabular_diagnosis
seeds: [0, 1, 2]
budget: {episodes: 10000, eval_episodes: 5, eval_every: 0, checkpoint_every: 2500}
scenarios:
  - {name: paper, preset: paper}
  - {name: paper-random-start, preset: paper, overrides: {uav.start_mode: random}}
  - {name: paper-grid-50m, preset: paper, overrides: {uav.grid_cell_m: 50.0}}
  - {name: paper-grid-100m, preset: paper, overrides: {uav.grid_cell_m: 100.0}}
agents:
  - {name: tabular}
  - {name: tabular, label: tabular-qinit-1, params: {q_init: -1.0}}
  - {name: random_walk, episodes: 50}
  - {name: mec_hover, episodes: 50}
