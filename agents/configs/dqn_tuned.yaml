# dqn tuned with Optuna on task 'paper-v1' (training layouts [0, 1] only).
# Budget per trial: 20 training episodes x 2 layout(s) x 1 seed(s) [0], scored by 1 greedy evaluation episode(s) each.
# Trials: 30 (18 pruned or failed); TPE sampler (seed 0), median pruner over 4 rungs.
# Best trial 12: mean evaluation coverage 0.802. A tiny budget on a shared 2-core machine:
# these are the best of a few short trials, not converged values.
# Date: 2026-12-15. Study: runs/tune/dqn-paper-20ep (study.db, trials.csv).
# Wall-clock of the trials: 648 s in all, on a shared 2-core machine (nice -n 10).
# Command: uavrl tune --agent dqn --task paper-v1 --layouts 0,1 --seeds 0 --trials 30 --episodes 20 --eval-episodes 1 --rungs 4 --startup-trials 6 --timeout 1800 --study-dir runs/tune/dqn-paper-20ep --ship agents/configs/dqn_tuned.yaml
variant:  # a named configuration: uavrl.agents.variants
  agent: dqn
  summary: "SB3 DQN with the hyperparameters of `agents/configs/dqn_tuned.yaml` (tuned on `paper`)."
  untuned: dqn
torch_threads: 1
observation: rich
learning_rate: 0.0027097054446461894
gamma: 0.9
exploration_fraction: 0.14960493959759283
exploration_final_eps: 0.04814913063124379
target_update_interval: 2000
train_freq: 4
batch_size: 64
learning_starts: 1000
net_arch:
- 128
- 128
