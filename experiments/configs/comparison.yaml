# Tabular Q-learning vs SB3 DQN and PPO vs the non-learning baselines, on the paper preset and on
# Al-Hourani's urban preset, 5 seeds. Every learner gets the same 500 training episodes (the
# same samples); "tabular-10k" is the paper's own budget of 10000 episodes (cheap for it). The
# baselines learn nothing and play 50 episodes for their curves. Each seed is a different random
# deployment of the UAVs (uav.start_seed = seed) on the same UE layout.
#
#   uavrl run experiments/configs/comparison.yaml --jobs 2
name: comparison
output: runs/comparison
seeds: [0, 1, 2, 3, 4]
budget:
  episodes: 500
  eval_episodes: 5
  eval_every: 100
  checkpoint_every: 100
scenarios:
  - {name: paper, preset: paper}
  - {name: urban, preset: urban}
agents:
  - {name: tabular}
  - {name: tabular, label: tabular-10k, episodes: 10000}
  - {name: dqn}
  - {name: ppo}
  - {name: mec_hover, episodes: 50}
  - {name: greedy, episodes: 50}
  - {name: random_walk, episodes: 50}
