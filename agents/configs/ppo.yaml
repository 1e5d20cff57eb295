# SB3 PPO on the per-UAV VecEnv (8-15 sub-envs share one policy). Defaults are SB3's documented
# PPO defaults, except gamma 0.9 (the paper's discount) and n_steps 512 (per sub-env: with one
# sub-env per UAV a rollout is still 4096-7680 transitions, like the default 2048 of 2-4 envs).
observation: position
policy: MlpPolicy
net_arch: [64, 64]
learning_rate: 3.0e-4
n_steps: 512
batch_size: 64
n_epochs: 10
gamma: 0.9
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
torch_threads: 1   # torch.set_num_threads; `uavrl train --torch-threads N` sets it when not given here
device: cpu        # cpu, cuda, cuda:K or auto; `uavrl train --device` sets it when not given here
