# mappo_batch tuned with Optuna on the standard split of task 'paper-voice-v1' (trained on its training layouts [2, 3, 5, 6, 7, 9, 10], a new one every episode;
# scored on validation layouts [18, 19, 20], training layouts held out of the pool).
# Budget per trial: 360 training episodes on the pool, scored on 3 layout(s), x 1 seed(s) [0], scored by 1 greedy evaluation episode(s) each.
# Trials: 10 (3 pruned or failed); TPE sampler (seed 0), median pruner over 3 rungs.
# Best trial 7: mean evaluation coverage 0.618. The best of 10 short trials,
# not converged values.
# Date: 2026-12-24. Study: runs/static/tune-mappo-pv (trials.csv, command.txt).
# Wall-clock of the trials: 1330 s in all, on machines with 2 CPUs.
# Command: uavrl tune --agent mappo_batch --task paper-voice-v1 --split standard --seeds 0 --trials 10 --episodes 360 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --study-dir runs/static/tune-mappo-pv --ship agents/configs/mappo_batch_tuned_voice.yaml --md docs/learners/tune-mappo_batch-paper-voice-v1.md
# Command: uavrl tune --agent mappo_batch --task paper-voice-v1 --split standard --seeds 0 --trials 10 --episodes 360 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --study-dir runs/static/tune-mappo-pv --ship agents/configs/mappo_batch_tuned_voice.yaml --md docs/learners/tune-mappo_batch-paper-voice-v1.md
# Command: uavrl tune --agent mappo_batch --task paper-voice-v1 --split standard --seeds 0 --trials 10 --episodes 360 --eval-episodes 1 --rungs 3 --startup-trials 4 --timeout 1200 --study-dir runs/static/tune-mappo-pv --ship agents/configs/mappo_batch_tuned_voice.yaml --md docs/learners/tune-mappo_batch-paper-voice-v1.md
variant:
  agent: mappo_batch
  summary: '`mappo_batch` tuned with Optuna on the standard split of task ''paper-voice-v1''
    (the file''s header states the study).'
  untuned: mappo_batch
  tuned_for: paper-voice-v1
torch_threads: 1
learning_rate: 0.0005801731752493119
anneal_lr: false
ent_coef: 0.0215754208552043
gamma: 0.95
gae_lambda: 0.9
clip_coef: 0.1
update_epochs: 8
minibatches: 4
hidden: 128
reward: own
