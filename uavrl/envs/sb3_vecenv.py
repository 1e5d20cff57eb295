"""The SB3 face: one ``VecEnv`` whose sub-environments are the B x N UAVs of a batch.

This is how SB3 shares one policy among agents: each UAV is a sub-env with its own observation
row, ``Discrete(7)`` action and reward r_n, and every SB3 algorithm that takes a VecEnv trains one
network on all of them (parameter sharing) with no change. The UAVs come from a
:class:`uavrl.engine.batched.BatchedSimulator` (B deployments stepped in one call) or from one
:class:`~uavrl.engine.simulator.Simulator` (B = 1: the batch of that simulator). Only real UAVs
are sub-envs (no padding): sub-env i is UAV ``uav_of[i]`` of deployment ``env_of[i]``. All UAVs
of a deployment end their episode together; the deployment then restarts and, as SB3 expects,
each of them gets the last observation in ``info["terminal_observation"]`` and a battery-out is
marked ``info["TimeLimit.truncated"]``; the deployment's first UAV carries ``"uavrl_episode"``
(the episode's :class:`~uavrl.engine.simulator.EpisodeStats`) and, when the batch keeps them,
``"uavrl_tbs_rate_loss"``.

``start`` (optional) plays the first part of every episode after each reset, with actions the
learner never sees: a warm start (``uavrl.agents.centre_start`` flies the UAVs to the circle
centres this way). Should the episode end during it (every UE served, or the battery out), the
next ``step`` ignores its actions and reports the end with zero rewards, so SB3 still counts
every episode.

This module imports stable-baselines3 (and so torch); the rest of ``uavrl`` does not.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from uavrl.core.errors import ConfigError, short_repr
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import check_mode
from uavrl.engine.simulator import N_ACTIONS, Simulator
from uavrl.envs.common import face_batch, observation_box
from uavrl.world.grid import HOVER


class UAVVecEnv(VecEnv):
    """sum_b N_b sub-envs: every UAV of every deployment of ``simulator`` (a batch, or one).

    Args:
        simulator: the batch, or one simulator (its batch of one is built here, keeping the
            episodes' rate losses for the harness).
        observation: the observation mode of every sub-env (see :mod:`uavrl.engine.observation`).
        start: a warm start played after each reset (one simulator only; a batch takes its own).
    """

    def __init__(
        self,
        simulator: Simulator | BatchedSimulator,
        observation: str = "position",
        start: Callable[[Simulator], None] | None = None,
    ) -> None:
        if start is not None and not callable(start):
            raise ConfigError("start", short_repr(start), "None or a function of the simulator")
        self.observation_mode = check_mode(observation)
        if isinstance(simulator, BatchedSimulator) and start is not None:
            raise ConfigError("start", short_repr(start), "None with a batch (give it to the batch)")
        batch = face_batch(simulator, observation, auto_reset=True, rate_loss=True, start=start)
        self.batch = batch
        self.start = batch.start
        obs_space = observation_box(self.observation_mode)
        self.env_of, self.uav_of = np.nonzero(batch.mask)
        self.render_mode = None
        super().__init__(len(self.env_of), obs_space, gym.spaces.Discrete(N_ACTIONS))
        self._joint = np.full((batch.n_envs, batch.n_uavs), HOVER, dtype=np.int64)  # padding hovers
        self._first = np.flatnonzero(self.uav_of == 0)  # sub-env of each deployment's first UAV

    @property
    def sim(self) -> Simulator:
        """The simulator of a batch of one (its first copy otherwise)."""
        return self.batch.simulators[0]

    def _flat(self, per_uav: np.ndarray) -> np.ndarray:
        return per_uav[self.env_of, self.uav_of]

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds else None
        self.batch.reset(seed=seed)
        self._reset_seeds()
        return self._flat(self.batch.observations(self.observation_mode))

    def step_async(self, actions: np.ndarray) -> None:
        self._joint[self.env_of, self.uav_of] = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        res = self.batch.step(self._joint)
        obs = self._flat(self.batch.observations(self.observation_mode))
        done_env = res.done
        dones = done_env[self.env_of]
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done_env.any():
            final = self._flat(self.batch.final_observations(res, self.observation_mode))
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final[i]
                infos[i]["TimeLimit.truncated"] = bool(res.truncated[self.env_of[i]])
            for i in self._first:
                b = int(self.env_of[i])
                if done_env[b]:
                    infos[i]["uavrl_episode"] = self.batch.final_stats(res, b)
                    if self.batch.rate_loss:
                        infos[i]["uavrl_tbs_rate_loss"] = self.batch.final_rate_loss(b)
        return obs, self._flat(res.rewards).astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
