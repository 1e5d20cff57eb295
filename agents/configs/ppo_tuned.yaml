# ppo tuned with Optuna on task 'paper' (training layouts [0] only).
# Budget per trial: 15 training episodes x 1 layout(s) x 1 seed(s) [0], scored by 1 greedy evaluation episode(s) each.
# Trials: 7 (4 pruned or failed); TPE sampler (seed 0), median pruner over 3 rungs.
# Best trial 1: mean evaluation coverage 0.730. A tiny budget on a shared 2-core machine:
# these are the best of a few short trials, not converged values.
# Date: 2026-12-14. Study: runs/tune/ppo-paper-15ep (study.db, trials.csv).
# Wall-clock of the trials: 823 s in all, on a shared 2-core machine (nice -n 10).
# Command: uavrl tune --agent ppo --preset paper --layouts 0 --seeds 0 --trials 8 --episodes 15 --eval-episodes 1 --rungs 3 --startup-trials 3 --timeout 900 --study-dir runs/tune/ppo-paper-15ep
# Command: uavrl tune --agent ppo --preset paper --layouts 0 --seeds 0 --trials 7 --episodes 15 --eval-episodes 1 --rungs 3 --startup-trials 3 --study-dir runs/tune/ppo-paper-15ep --ship agents/configs/ppo_tuned.yaml
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo
  summary: "SB3 PPO with the hyperparameters of `agents/configs/ppo_tuned.yaml` (tuned on `paper`)."
  untuned: ppo
torch_threads: 1
observation: local
learning_rate: 0.0005899745093938507
n_steps: 256
batch_size: 128
n_epochs: 4
gamma: 0.95
gae_lambda: 0.95
clip_range: 0.1
ent_coef: 0.006457010518456692
net_arch:
- 64
- 64
