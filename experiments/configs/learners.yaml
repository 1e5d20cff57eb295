# The learners of issue #12 beside the untuned ones and the enclosing-circle baseline, on the
# paper preset's layout 0, with evaluations every 20 (50) episodes for the time-to-score table
# and the learning curves against env steps and wall-clock (docs/learners/summary.md). A small
# budget on a shared 2-core machine: 2 seeds, 100 episodes for the deep learners (the `paper`
# task's train_episodes), 400 for the coarse tabular agent.
#
#   uavrl run experiments/configs/learners.yaml --jobs 1
name: learners
output: runs/learners
seeds: [0, 1]
budget: {episodes: 100, eval_episodes: 1, eval_every: 20, checkpoint_every: 0}
scenarios:
  - {name: paper, preset: paper}
agents:
  - {name: mec_hover, episodes: 2}
  - {name: tabular_coarse, episodes: 400}
  - {name: mappo}
  - {name: ppo_tuned}
  - {name: ppo}
