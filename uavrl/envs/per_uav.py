"""A one-UAV gymnasium face: ``Discrete(7)`` actions, for DQN code outside SB3 (CleanRL, your own).

``uavrl/UAVBS-PerUAV-v0`` is the simulator seen by one UAV (``uav``, default 0): its observation
row, its own action (one of the 7 grid moves) and its own reward r_n. The other UAVs follow
``others``:

- ``"hover"`` (default): they stay where they start;
- ``"random"``: uniformly random moves (seeded by ``reset(seed=...)``);
- a callable ``others(simulator) -> (N,) int actions``: any policy (the entry for UAV ``uav`` is
  replaced by the agent's action), e.g. a trained agent's ``act``.

``terminated``: every discovered UE served; ``truncated``: the battery is spent. To train one
shared Q-network for all UAVs (SB3's way) use the SB3 VecEnv (:mod:`uavrl.envs.sb3_vecenv`) or
the PettingZoo face; this one is for single-agent code that needs ``Discrete`` actions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from uavrl.core.errors import ConfigError
from uavrl.engine.observation import observe
from uavrl.engine.simulator import N_ACTIONS, Simulator, StepResult
from uavrl.envs.common import SimulatorFace, observation_box
from uavrl.world.grid import HOVER

OTHERS = ("hover", "random")


class PerUAVEnv(SimulatorFace, gym.Env):
    """One UAV of the simulator as a single-agent env (registered as ``uavrl/UAVBS-PerUAV-v0``).

    Args:
        uav: the UAV this env controls (0..N-1).
        others: ``"hover"``, ``"random"`` or a callable giving the joint action of the others.
        simulator / **simulator_kwargs: as :class:`~uavrl.envs.gym_env.UAVBSEnv` (``preset``
            by keyword here).
        observation: ``"position"`` or ``"rich"`` (this UAV's row).
        render_mode: ``None`` or ``"rgb_array"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        uav: int = 0,
        others: str | Callable[[Simulator], NDArray[np.int64]] = "hover",
        *,
        observation: str = "position",
        render_mode: str | None = None,
        simulator: Simulator | None = None,
        **simulator_kwargs: Any,
    ) -> None:
        self.open_face(simulator, observation, render_mode, **simulator_kwargs)
        n = self.sim.n_uavs
        if isinstance(uav, bool) or not isinstance(uav, (int, np.integer)) or not 0 <= uav < n:
            raise ConfigError("uav", uav, f"an integer in [0, {n - 1}] (this scenario has {n} UAVs)")
        if not callable(others) and others not in OTHERS:
            raise ConfigError("others", others, "'hover', 'random' or a callable(simulator) -> actions")
        self.uav = int(uav)
        self.others = others
        self.observation_space = observation_box(self.observation_mode)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)

    def _obs(self) -> NDArray[np.float32]:
        return observe(self.sim, self.observation_mode)[self.uav]

    def _info(self, result: StepResult) -> dict[str, Any]:
        return {
            "uav_rewards": result.rewards,
            "served": int(result.served[self.uav]),
            "m_total": float(self.sim.m_total[self.uav]),
            "coverage": self.sim.stats.coverage,
            "success": result.terminated,
        }

    def _joint(self, action: int) -> NDArray[np.int64]:
        n = self.sim.n_uavs
        if callable(self.others):
            joint = np.asarray(self.others(self.sim), dtype=np.int64).reshape(n).copy()
        elif self.others == "random":
            joint = self.np_random.integers(0, N_ACTIONS, n).astype(np.int64)
        else:
            joint = np.full(n, HOVER, dtype=np.int64)
        joint[self.uav] = action
        return joint

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        result = self.sim.reset(seed=seed)
        return self._obs(), self._info(result)

    def step(self, action: int) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ConfigError("action", action, f"an integer in [0, {N_ACTIONS - 1}]")
        result = self.sim.step(self._joint(int(action)))
        reward = float(result.rewards[self.uav])
        return self._obs(), reward, result.terminated, result.truncated, self._info(result)
