# ppo_from_centres tuned with Optuna on task 'paper-voice-v1' (training layouts [0, 1] only).
# Budget per trial: 150 training episodes x 2 layout(s) x 1 seed(s) [0], scored by 1 greedy evaluation episode(s) each.
# Trials: 14 (2 pruned or failed); TPE sampler (seed 0), median pruner over 3 rungs.
# Best trial 11: mean evaluation coverage 0.730. The best of 14 short trials,
# not converged values.
# Date: 2026-12-15. Study: runs/tune/ppo_from_centres-paper-voice (trials.csv, command.txt).
# Wall-clock of the trials: 1320 s in all, on machines with 2 CPUs.
# Command: uavrl tune --agent ppo_from_centres --task paper-voice-v1 --layouts 0,1 --seeds 0 --trials 7 --episodes 150 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --storage journal:runs/tune/fc-paper-voice.journal --study-dir runs/tune/ppo_from_centres-paper-voice
# Command: uavrl tune --agent ppo_from_centres --task paper-voice-v1 --layouts 0,1 --seeds 0 --trials 7 --episodes 150 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --storage journal:runs/tune/fc-paper-voice.journal --study-dir runs/tune/ppo_from_centres-paper-voice
# Command: uavrl tune --agent ppo_from_centres --task paper-voice-v1 --layouts 0,1 --seeds 0 --trials 14 --episodes 150 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --storage journal:runs/tune/fc-paper-voice.journal --study-dir runs/tune/ppo_from_centres-paper-voice --ship agents/configs/ppo_from_centres_voice.yaml
variant:  # a named configuration: uavrl.agents.variants
  agent: ppo_from_centres
  summary: "SB3 PPO tuned with the warm start on `paper-voice-v1` (`configs/ppo_from_centres_voice.yaml`)."
  tuned_for: paper-voice-v1
  tuned_config: ppo_from_centres_voice
torch_threads: 1
observation: local
learning_rate: 0.001477276611085381
n_steps: 128
batch_size: 128
n_epochs: 4
gamma: 0.95
gae_lambda: 0.95
clip_range: 0.1
ent_coef: 0.00010500816177482265
net_arch:
- 128
- 128
