"""The TorchRL faces: an ``EnvBase`` over the batch, and the PettingZoo face through TorchRL's wrapper.

Needs the ``marl`` extra (``pip install .[marl]``: torchrl, tensordict); ``import uavrl`` does not
import torchrl (this module imports it only when a face is built).

:func:`make_torchrl_batch_env` (the TorchRL face over the batch): a TorchRL ``EnvBase`` of
``batch_size [B]`` over one :class:`uavrl.engine.batched.BatchedSimulator`, so B deployments step
in one compiled call and each TensorDict carries all of them. The UAVs form one TorchRL group,
``"uav"`` (the agents' dimension after the batch's):

- ``("uav", "observation")``: (B, N, F) float32, each UAV's row of the observation mode;
- ``("uav", "action")``: (B, N) int64, one of the 7 grid moves (categorical);
- ``("uav", "reward")``: (B, N, 1) float32, each UAV's own r_n;
- ``"state"``: (B, 5 N + 2) float32 in [0, 1], the global state a centralised critic sees
  (:func:`uavrl.engine.observation.global_state`);
- ``"done"`` / ``"terminated"`` / ``"truncated"``: (B, 1) bool; all UAVs of a deployment end
  together (terminated: every discovered UE served; truncated: the battery spent).

An episode's end follows TorchRL's convention: the step that ends it returns its last observation
and state in ``"next"``; ``reset`` with a ``"_reset"`` mask (what TorchRL's collectors and
``rollout`` send) then gives the ended copies' first observation of their next episode, while the
others go on. (Inside the batch the ended copies have already restarted, as every batched face
does, so that reset costs nothing.) A ``reset`` without a mask, or with every copy in it, restarts
every copy; a mask holding a copy whose episode goes on (but not every copy) is refused, since a
copy restarts alone only at its episode's end. A seed set by ``set_seed(s)`` seeds copy b's next
full reset with s + b.

:func:`make_torchrl_env` (B = 1, the PettingZoo face through TorchRL's ``PettingZooWrapper``) is
what the BenchMARL task wraps; the batched face is the one to train on.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uavrl.core.errors import ConfigError
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import FEATURES, check_mode, observation_bounds, state_size
from uavrl.engine.simulator import N_ACTIONS
from uavrl.envs.common import build_batch, face_batch, task_batch

GROUP = "uav"
"""The TorchRL group holding every UAV."""


def make_torchrl_batch_env(
    num_envs: int = 8,
    task: str | None = None,
    observation: str = "position",
    device: str = "cpu",
    batch: BatchedSimulator | None = None,
    seed: int | None = None,
    **kwargs: Any,
) -> Any:  # UAVTorchRLEnv (an EnvBase); not named here so that importing uavrl needs no torchrl
    """The TorchRL face over a batch of B = ``num_envs`` deployments, ``batch_size [B]``.

    Args:
        num_envs: B (ignored with ``batch``, or with ``scenario_seeds`` in ``kwargs``).
        task: a registered task id (e.g. ``"mobile-v1"``): B copies of its simulator, each in its
            own world; ``kwargs`` then takes ``layout``, ``task_seed`` (the task's config seed,
            default 0), ``split`` and ``backend`` (see :func:`uavrl.envs.common.task_batch`).
        observation: the observation mode of every UAV.
        device: the torch device of the TensorDicts.
        batch: a prebuilt batch to face instead (built with ``auto_reset=True``).
        seed: seed of the first reset (copy b gets seed + b); None leaves it unseeded.
        **kwargs: without ``task``, how to build the batch (:func:`uavrl.envs.common.build_batch`:
            preset, config, overrides, scenario_seed, scenario_seeds, backend, leaf overrides).
    """
    finals = ("position", check_mode(observation))
    if batch is None and task is not None:
        task_seed = kwargs.pop("task_seed", 0)
        batch = task_batch(num_envs, task, seed=task_seed, final_modes=finals, **kwargs)
    elif batch is None:
        batch = build_batch(num_envs, final_modes=finals, **kwargs)
    elif kwargs or task is not None:
        raise ConfigError("batch", "a batch with task or configuration keywords", "one of the two")
    env_class = _env_class()
    env = env_class(face_batch(batch, observation, auto_reset=True), observation, device)
    if seed is not None:
        env.set_seed(seed)
    return env


def _env_class() -> type:
    """The EnvBase subclass, defined on first use (torchrl is an optional extra)."""
    global _ENV_CLASS
    if _ENV_CLASS is None:
        _ENV_CLASS = _define_env_class()
    return _ENV_CLASS


_ENV_CLASS: type | None = None


def _define_env_class() -> type:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase

    class UAVTorchRLEnv(EnvBase):
        """B deployments of one :class:`BatchedSimulator` as a TorchRL env (see the module)."""

        def __init__(self, batch: BatchedSimulator, observation: str, device: Any = "cpu") -> None:
            if not bool(np.all(batch.mask)):
                raise ConfigError(
                    "batch", f"copies of {sorted(set(batch.n_uavs_each.tolist()))} UAVs", "one UAV count"
                )
            b, n = batch.n_envs, batch.n_uavs
            super().__init__(device=device, batch_size=torch.Size([b]))
            self.batch = batch
            self.observation_mode = observation
            self._seed: int | None = None
            self._ended = np.zeros(b, dtype=bool)  # the copies whose episode the last step ended
            low, high = observation_bounds(observation)
            f = FEATURES[observation]
            obs_shape = (b, n, f)
            low_t = torch.tensor(np.broadcast_to(low, (f,)), dtype=torch.float32).expand(obs_shape)
            high_t = torch.tensor(np.broadcast_to(high, (f,)), dtype=torch.float32).expand(obs_shape)
            self.observation_spec = Composite(
                {
                    GROUP: Composite(
                        {"observation": Bounded(low_t, high_t, shape=obs_shape, dtype=torch.float32)},
                        shape=(b, n),
                    ),
                    "state": Bounded(0.0, 1.0, shape=(b, state_size(n)), dtype=torch.float32),
                },
                shape=(b,),
            )
            self.action_spec = Composite(
                {GROUP: Composite({"action": Categorical(N_ACTIONS, shape=(b, n))}, shape=(b, n))},
                shape=(b,),
            )
            self.reward_spec = Composite(
                {GROUP: Composite({"reward": Unbounded(shape=(b, n, 1))}, shape=(b, n))}, shape=(b,)
            )
            flag = Categorical(2, shape=(b, 1), dtype=torch.bool)
            self.done_spec = Composite(
                {"done": flag.clone(), "terminated": flag.clone(), "truncated": flag.clone()}, shape=(b,)
            )

        def _tensor(self, x: np.ndarray, dtype: Any = None) -> Any:
            """A copy (the batch reuses, and lends read-only, its arrays)."""
            return torch.tensor(np.array(x), dtype=dtype, device=self.device)

        def _observation(self, obs: np.ndarray, state: np.ndarray, ended: np.ndarray) -> dict:
            b, n = self.batch.n_envs, self.batch.n_uavs
            end = self._tensor(ended, torch.bool).reshape(b, 1)
            return {
                GROUP: TensorDict(
                    {"observation": self._tensor(obs, torch.float32)}, batch_size=(b, n), device=self.device
                ),
                "state": self._tensor(state, torch.float32),
                "done": end.clone(),
                "terminated": torch.zeros_like(end),
                "truncated": torch.zeros_like(end),
            }

        def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
            mask = None if tensordict is None else tensordict.get("_reset", None)
            ended, self._ended = self._ended, np.zeros(self.batch.n_envs, dtype=bool)
            wanted = None if mask is None else mask.reshape(-1).cpu().numpy()
            if wanted is not None and not (wanted & ~ended).any():
                pass  # the ended copies restarted inside the step that ended them; the others go on
            elif wanted is None or wanted.all():
                seed, self._seed = self._seed, None
                self.batch.reset(seed=seed)
            else:
                raise ValueError(
                    "_reset: copies whose episode goes on cannot restart alone; reset every copy "
                    "or those whose episode ended"
                )
            obs = self.batch.observations(self.observation_mode)
            state = self.batch.global_states()
            out = self._observation(obs, state, np.zeros(self.batch.n_envs, dtype=bool))
            return TensorDict(out, batch_size=self.batch_size, device=self.device)

        def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
            actions = tensordict.get((GROUP, "action")).detach().cpu().numpy()
            res = self.batch.step(np.asarray(actions, dtype=np.int64))
            done = res.done
            self._ended = done.copy()
            obs = self.batch.observations(self.observation_mode)
            state = self.batch.global_states()
            if done.any():  # the ended copies' last observation, not their restart's first
                obs, state = obs.copy(), state.copy()
                obs[done] = self.batch.final_observations(res, self.observation_mode)[done]
                state[done] = self.batch.final_global_states(res)[done]
            out = self._observation(obs, state, done)
            b = self.batch.n_envs
            out["terminated"] = self._tensor(res.terminated, torch.bool).reshape(b, 1)
            out["truncated"] = self._tensor(res.truncated, torch.bool).reshape(b, 1)
            out[GROUP]["reward"] = self._tensor(res.rewards, torch.float32)[..., None]
            return TensorDict(out, batch_size=self.batch_size, device=self.device)

        def _set_seed(self, seed: int | None) -> None:
            self._seed = None if seed is None else int(seed)

    return UAVTorchRLEnv


def make_torchrl_env(
    device: str = "cpu", seed: int | None = None, **env_kwargs: Any
) -> Any:  # torchrl.envs.EnvBase; not named here so that importing uavrl needs no torchrl
    """A TorchRL ``EnvBase`` over :class:`uavrl.envs.pettingzoo_env.UAVBSParallelEnv` (B = 1).

    The UAVs form the group ``"uav"``: ``("uav", "observation")`` (N, F), ``("uav", "action")``
    (N,) categorical, ``("uav", "reward")`` (N, 1), each UAV's own r_n; ``done`` / ``terminated``
    / ``truncated`` follow the PettingZoo face (all UAVs end together).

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
