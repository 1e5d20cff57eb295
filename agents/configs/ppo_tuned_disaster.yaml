# ppo tuned with Optuna on task 'disaster-v1' (training layouts [0, 1] only).
# Budget per trial: 40 training episodes x 2 layout(s) x 1 seed(s) [0], scored by 1 greedy evaluation episode(s) each.
# Trials: 16 (5 pruned or failed); TPE sampler (seed 0), median pruner over 3 rungs.
# Best trial 9: mean evaluation coverage 0.305. The best of 16 short trials,
# not converged values.
# Date: 2026-12-15. Study: runs/tune/ppo-disaster-40ep (trials.csv, command.txt).
# Wall-clock of the trials: 1366 s in all, on a machine with 2 CPUs.
# Command: uavrl tune --agent ppo --task disaster-v1 --layouts 0,1 --seeds 0 --trials 16 --episodes 40 --eval-episodes 1 --rungs 3 --startup-trials 5 --timeout 1800 --study-dir runs/tune/ppo-disaster-40ep
# Command: uavrl tune --agent ppo --task disaster-v1 --layouts 0,1 --seeds 0 --trials 16 --episodes 40 --eval-episodes 1 --rungs 3 --startup-trials 5 --timeout 1800 --study-dir runs/tune/ppo-disaster-40ep --ship agents/configs/ppo_tuned_disaster.yaml
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo
  summary: "SB3 PPO with the parameters of `agents/configs/ppo_tuned_disaster.yaml` (tuned on disaster-v1)."
  untuned: ppo
  tuned_for: disaster-v1
torch_threads: 1
observation: rich
learning_rate: 0.0005381574698700344
n_steps: 256
batch_size: 64
n_epochs: 4
gamma: 0.9
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.017150356683758354
net_arch:
- 64
- 64
