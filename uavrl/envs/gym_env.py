"""The gymnasium face: one joint environment, ``MultiDiscrete([7] * N)`` actions, system reward."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from uavrl.engine.observation import observe
from uavrl.engine.simulator import N_ACTIONS, StepResult
from uavrl.envs.common import SimulatorFace, observation_box
from uavrl.tasks.registry import make_simulator


class UAVBSEnv(SimulatorFace, gym.Env):
    """UAV base stations restoring coverage (registered as ``uavrl/UAVBS-v0``).

    Observation: (N, F) float32, one row per UAV (see :mod:`uavrl.engine.observation`). Action: one of
    the 7 grid moves per UAV. Reward: r_sys = sum_n r_n; ``info["uav_rewards"]`` holds the r_n.
    ``terminated``: every discovered UE served; ``truncated``: battery spent.

    Args:
        preset: config preset name.
        observation: ``"position"``, ``"rich"`` or ``"local"`` (see :mod:`uavrl.engine.observation`).
        render_mode: ``None`` or ``"rgb_array"``.
        simulator: a simulator to face instead of building one.
        **simulator_kwargs: config, overrides, scenario_seed (seed of the UE point process),
            scenario_path (a saved ``.npz`` scenario instead of a generated one), backend
            (``"fast"``, ``"reference"`` or ``"spatial"``) and leaf overrides
            (see :func:`uavrl.envs.common.build_simulator`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def make_spaces(self) -> None:
        self.observation_space = observation_box(self.observation_mode, self.sim.n_uavs)
        self.action_space = gym.spaces.MultiDiscrete([N_ACTIONS] * self.sim.n_uavs)

    def _info(self, result: StepResult) -> dict[str, Any]:
        stats = self.sim.stats
        return {
            "uav_rewards": result.rewards,
            "served": result.served,
            "m_total": self.sim.m_total.copy(),
            "coverage": stats.coverage,
            "success": result.terminated,
            "battery": self.sim.battery,
            "episode_stats": dataclasses.asdict(stats),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        result = self.sim.reset(seed=seed)
        return observe(self.sim, self.observation_mode), self._info(result)

    def step(
        self, action: NDArray[np.int64]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        result = self.sim.step(np.asarray(action, dtype=np.int64))
        obs = observe(self.sim, self.observation_mode)
        return obs, result.system_reward, result.terminated, result.truncated, self._info(result)


def make_env(
    task: str = "paper", layout: int | None = None, seed: int = 0, split: str = "train", **kwargs: Any
) -> UAVBSEnv:
    """The gymnasium environment of a task (the entry point of ``uavrl/<task id>``)."""
    sim = make_simulator(
        task, layout, seed, split, backend=kwargs.pop("backend", "fast"), record_trajectory=True
    )
    return UAVBSEnv(simulator=sim, **kwargs)
