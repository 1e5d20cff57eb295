# A one-minute check that every agent runs through the harness (CI-sized).
#   uavrl run experiments/configs/smoke.yaml --jobs 2
name: smoke
output: runs/smoke
seeds: [0, 1]
budget: {episodes: 5, eval_episodes: 2, eval_every: 0, checkpoint_every: 0}
scenarios:
  - {name: paper-short, preset: paper, overrides: {uav.battery_steps: 30}}
agents: [tabular, dqn, ppo, mec_hover, greedy, random_walk]
