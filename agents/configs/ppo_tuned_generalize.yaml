# ppo tuned with Optuna on task 'generalize-v1' (trained on its training layouts [0, 4, 11, 13, 14, 22, 23, 26, 27, 28, 29, 34, 39, 45, 46, 47], a new one every episode;
# scored on validation layouts [48, 54, 56], training layouts held out of the pool).
# Budget per trial: 60 training episodes on the pool, scored on 3 layout(s), x 1 seed(s) [0], scored by 2 greedy evaluation episode(s) each.
# Trials: 20 (10 pruned or failed); TPE sampler (seed 0), median pruner over 3 rungs.
# Best trial 3: mean evaluation coverage 0.697. The best of 20 short trials,
# not converged values.
# Date: 2026-12-15. Study: runs/tune/ppo-generalize-60ep (study.db, trials.csv).
# Wall-clock of the trials: 996 s in all, on a machine with 2 CPUs.
# Command: uavrl tune --agent ppo --task generalize-v1 --seeds 0 --trials 20 --episodes 60 --eval-episodes 2 --rungs 3 --startup-trials 6 --timeout 1800 --study-dir runs/tune/ppo-generalize-60ep
# Command: uavrl tune --agent ppo --task generalize-v1 --seeds 0 --trials 20 --episodes 60 --eval-episodes 2 --rungs 3 --startup-trials 6 --timeout 1800 --study-dir runs/tune/ppo-generalize-60ep --ship agents/configs/ppo_tuned_generalize.yaml
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo
  summary: "SB3 PPO with the parameters of `agents/configs/ppo_tuned_generalize.yaml` (tuned on generalize-v1)."
  untuned: ppo
  tuned_for: generalize-v1
torch_threads: 1
observation: rich
learning_rate: 0.001235896055013618
n_steps: 128
batch_size: 256
n_epochs: 4
gamma: 0.9
gae_lambda: 0.9
clip_range: 0.2
ent_coef: 0.006328788700407498
net_arch:
- 128
- 128
