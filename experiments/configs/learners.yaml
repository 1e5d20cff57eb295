# The learners side by side on the paper task, for time-to-score: every learner trains 120
# episodes (36,000 joint steps) with a greedy evaluation every 10 episodes, so that the first
# evaluation at the enclosing-circle baseline's coverage (`uavrl summarize`: time_to_score.csv)
# is found within 10 episodes; learning curves against episodes, steps and wall-clock. Two seeds
# (uav.start_seed = seed: a different random deployment of the UAVs on UE layout 0).
#
#   uavrl run experiments/configs/learners.yaml --jobs 1 && uavrl summarize runs/learners
name: learners
output: runs/learners
seeds: [0, 1]
budget:
  episodes: 120
  eval_episodes: 1
  eval_every: 10
  checkpoint_every: 40
scenarios:
  - {name: paper, preset: paper}
agents:
  - {name: tabular_coarse}
  - {name: tabular_100m}
  - {name: dqn}
  - {name: dqn_tuned}
  - {name: ppo}
  - {name: ppo_tuned}
  - {name: ppo_from_centres}
  - {name: cem_placement}
  - {name: mappo}
  - {name: vdn}
  - {name: mec_hover, episodes: 10}
