# SB3 DQN on the per-UAV VecEnv. Defaults are SB3's documented DQN defaults, except:
#   gamma 0.9 (the paper's discount, so that every agent optimises the same objective) and
#   buffer_size 100000 (the zoo's usual size; 1e6 transitions of 3 floats is needless memory).
observation: position
policy: MlpPolicy
net_arch: [64, 64]
learning_rate: 1.0e-4
buffer_size: 100000
learning_starts: 100
batch_size: 32
tau: 1.0
gamma: 0.9
train_freq: 4
gradient_steps: 1
target_update_interval: 10000
exploration_fraction: 0.1
exploration_initial_eps: 1.0
exploration_final_eps: 0.05
max_grad_norm: 10.0
torch_threads: 1   # torch.set_num_threads; `uavrl train --torch-threads N` sets it when not given here
device: cpu        # cpu, cuda, cuda:K or auto; `uavrl train --device` sets it when not given here
