"""The TorchRL face: the PettingZoo face through TorchRL's ``PettingZooWrapper``.

Needs the ``marl`` extra (``pip install .[marl]``: torchrl, tensordict). The UAVs form one
TorchRL group, ``"uav"``, so a TensorDict step carries ``("uav", "observation")`` of shape
(N, F), ``("uav", "action")`` of shape (N,) (categorical, one of the 7 grid moves) and
``("uav", "reward")`` of shape (N, 1) (each UAV's own r_n); ``done`` / ``terminated`` /
``truncated`` follow the PettingZoo face (all UAVs end together).
"""

from __future__ import annotations

from typing import Any

GROUP = "uav"
"""The TorchRL group holding every UAV."""


def make_torchrl_env(
    device: str = "cpu", seed: int | None = None, **env_kwargs: Any
) -> Any:  # torchrl.envs.EnvBase; not named here so that importing uavrl needs no torchrl
    """A TorchRL ``EnvBase`` over :class:`uavrl.envs.pettingzoo_env.UAVBSParallelEnv`.

    Args:
        device: the torch device of the TensorDicts.
        seed: seed of the first reset (TorchRL's ``set_seed``); None leaves it unseeded.
        **env_kwargs: the PettingZoo face's keyword arguments (preset, overrides, scenario_seed,
            observation, ...).
    """
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from uavrl.envs.pettingzoo_env import UAVBSParallelEnv

    env = UAVBSParallelEnv(**env_kwargs)
    return PettingZooWrapper(
        env,
        categorical_actions=True,
        use_mask=False,  # every UAV acts at every step; all end together
        group_map={GROUP: list(env.possible_agents)},
        device=device,
        seed=seed,
    )
