"""The gymnasium vector face: ``num_envs`` deployments as one ``gymnasium.vector.VectorEnv``.

Stepped by :class:`uavrl.engine.batched.BatchedSimulator` (the compiled copies in one call, the
batch over the cores), not by one process or one Python call per environment; every world
(walking users, aftershocks, the energy battery, a new layout per episode) acts per copy inside
it. Each sub-environment is the joint environment of :class:`uavrl.envs.gym_env.UAVBSEnv`:
(N, F) observations, one of the 7 grid moves per UAV, the system reward r_sys. Autoreset is
gymnasium's ``SAME_STEP``: the step that ends an episode returns the next episode's first
observation, with the last one in ``info["final_obs"]`` (masked by ``info["_final_obs"]``) and
the episode's totals in ``info["episode"]`` (``r``: return, ``l``: length, ``success``,
``coverage``), masked by ``info["_episode"]``. Per-UAV rewards are ``info["uav_rewards"]``
(num_envs, N).

``gymnasium.make_vec("uavrl/<id>", num_envs=B)`` builds it for every registered id (the
``vector_entry_point`` of the id: :class:`UAVBSVectorEnv` for the ``UAVBS`` ids,
:func:`make_task_vector_env` for the task ids).

Different layouts (``scenario_seeds``) may have different N: observations and actions are
padded to the largest, ``info["uav_mask"]`` marks the real UAVs and padded actions are ignored.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import check_mode
from uavrl.engine.simulator import N_ACTIONS
from uavrl.envs.common import build_batch, face_batch, observation_box, task_batch


class UAVBSVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` UAV deployments stepped together.

    Args:
        num_envs: B, the number of deployments (ignored with ``scenario_seeds`` or ``batch``).
        observation: ``"position"`` (computed in the compiled step), ``"rich"`` or ``"local"``.
        batch: a prebuilt batch to face instead (e.g. :meth:`BatchedSimulator.for_training`).
        **batch_kwargs: how to build the batch otherwise (:func:`uavrl.envs.common.build_batch`):
            preset, config, overrides and leaf overrides (as for ``UAVBSEnv``; a dynamic config
            gives every copy its own world), scenario_seed (the UE seed of the one deployment all
            B copies share), scenario_seeds (one deployment per seed instead: different layouts,
            padded) and backend (``"fast"``, ``"reference"`` or ``"spatial"``).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 8,
        *,
        observation: str = "position",
        batch: BatchedSimulator | None = None,
        **batch_kwargs: Any,
    ) -> None:
        self.observation_mode = check_mode(observation)
        if batch is None:
            finals = ("position", self.observation_mode)
            batch = build_batch(num_envs, final_modes=finals, **batch_kwargs)
        self.batch = face_batch(batch, observation)
        self.num_envs = self.batch.n_envs
        n = self.batch.n_uavs
        self.single_observation_space = observation_box(self.observation_mode, n)
        self.single_action_space = gym.spaces.MultiDiscrete([N_ACTIONS] * n)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every deployment; an int ``seed`` seeds deployment b with seed + b."""
        if isinstance(seed, (list, tuple)):
            raise ValueError("UAVBSVectorEnv takes one int seed (deployment b gets seed + b)")
        self.batch.reset(seed=seed)
        return self.batch.observations(self.observation_mode), {"uav_mask": self.batch.mask.copy()}

    def step(
        self, actions: NDArray[np.int64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        res = self.batch.step(actions)
        obs = self.batch.observations(self.observation_mode)
        done = res.done
        infos: dict[str, Any] = {
            "uav_rewards": res.rewards,
            "coverage": res.coverage,
            "uav_mask": self.batch.mask.copy(),
        }
        if done.any():
            final = self.batch.final_observations(res, self.observation_mode)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for b in np.flatnonzero(done):
                final_obs[b] = final[b]
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["episode"] = {
                "r": np.where(done, res.episode_returns, 0.0),
                "l": np.where(done, res.episode_steps, 0),
                "success": res.terminated.copy(),
                "coverage": np.where(done, res.coverage, 0.0),
            }
            infos["_episode"] = done.copy()
        return obs, res.system_rewards, res.terminated, res.truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


def make_task_vector_env(
    num_envs: int = 8,
    task: str = "paper",
    layout: int | None = None,
    seed: int = 0,
    split: str = "train",
    observation: str = "position",
    backend: str = "fast",
    **kwargs: Any,
) -> UAVBSVectorEnv:
    """``num_envs`` copies of a task's simulator as one vector env (the vector entry point of
    ``uavrl/<task id>``): copies of its layout, each in its own world, or, for a ``per-episode``
    task, copies that each draw a new layout from the pool at every reset."""
    kwargs.pop("max_episode_steps", None)  # gymnasium's, unused: the battery ends an episode
    if kwargs:
        raise ValueError(f"unknown arguments for a task's vector env: {sorted(kwargs)}")
    finals = ("position", check_mode(observation))
    batch = task_batch(num_envs, task, layout, seed, split, backend, final_modes=finals)
    return UAVBSVectorEnv(batch=batch, observation=observation)
