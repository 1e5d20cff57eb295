"""The PettingZoo face: a ``ParallelEnv`` with one ``Discrete(7)`` agent per UAV and its own r_n."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from uavrl.engine.observation import global_state, observe, state_size
from uavrl.engine.simulator import N_ACTIONS
from uavrl.envs.common import SimulatorFace, observation_box
from uavrl.world.grid import HOVER


def agent_name(n: int) -> str:
    """The PettingZoo name of UAV n."""
    return f"uav_{n}"


class UAVBSParallelEnv(SimulatorFace, ParallelEnv):
    """UAV base stations as a PettingZoo parallel environment.

    Agents are ``uav_0 .. uav_{N-1}``; each observes its own row of :func:`observe` and earns
    its own r_n. All agents terminate together (every discovered UE served) or are truncated
    together (battery spent); afterwards ``agents`` is empty until ``reset``. ``state()`` is the
    global state a centralised critic sees, ``(5 N + 2,)`` float32 in [0, 1] (see
    :func:`uavrl.engine.observation.global_state`). Keyword arguments are those of
    :class:`uavrl.envs.gym_env.UAVBSEnv`.
    """

    metadata = {"render_modes": ["rgb_array"], "name": "uavrl_uavbs_v0", "is_parallelizable": True}

    def make_spaces(self) -> None:
        self.possible_agents = [agent_name(n) for n in range(self.sim.n_uavs)]
        self.agents: list[str] = []
        box = observation_box(self.observation_mode)
        self.observation_spaces = {a: box for a in self.possible_agents}
        self.action_spaces = {a: gym.spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self.state_space = gym.spaces.Box(0.0, 1.0, shape=(state_size(self.sim.n_uavs),), dtype=np.float32)

    def observation_space(self, agent: str) -> gym.spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gym.spaces.Space:
        return self.action_spaces[agent]

    def state(self) -> NDArray[np.float32]:
        """The global state (every UAV's position, served and associated fractions, battery,
        coverage), for centralised critics."""
        return global_state(self.sim)

    def _observations(self) -> dict[str, NDArray[np.float32]]:
        obs = observe(self.sim, self.observation_mode)
        return {a: obs[n] for n, a in enumerate(self.possible_agents)}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        self.sim.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        joint = np.full(self.sim.n_uavs, HOVER, dtype=np.int64)  # an agent without an action hovers
        for n, a in enumerate(self.possible_agents):
            if a in actions:
                joint[n] = int(actions[a])
        result = self.sim.step(joint)
        obs = self._observations()
        names = self.possible_agents
        rewards = {a: float(result.rewards[n]) for n, a in enumerate(names)}
        terminations = {a: result.terminated for a in names}
        truncations = {a: result.truncated for a in names}
        infos = {
            a: {"served": int(result.served[n]), "m_total": float(self.sim.m_total[n])}
            for n, a in enumerate(names)
        }
        if result.terminated or result.truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def close(self) -> None:
        pass


def parallel_env(**kwargs: Any) -> UAVBSParallelEnv:
    """PettingZoo-style constructor."""
    return UAVBSParallelEnv(**kwargs)
