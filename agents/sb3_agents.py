"""SB3 DQN and PPO on the same 7-action space as the tabular agent.

Every UAV is a sub-env of one :class:`~uavrl.envs.sb3_vecenv.UAVVecEnv`, so one network is
shared by all UAVs (parameter sharing, SB3's idiom for many agents) and each UAV acts in
``Discrete(7)`` on its own observation with its own reward r_n. With ``observation: position``
the network sees exactly the tabular agent's state. Hyperparameters come from
``agents/configs/{dqn,ppo}.yaml`` and can be overridden key by key; every one is type- and
range-checked (``param_checks``) before SB3 sees it.

Training length is counted in episodes like every other agent: ``learn(episodes)`` stops SB3 at
the end of the requested episode (``total_timesteps`` is only an upper bound, used by SB3's
schedules). SB3's own TensorBoard tags are written under ``<log_dir>/sb3`` (x axis: SB3's
``num_timesteps``, continued across resumes: a resumed run purges what a killed one wrote after
its checkpoint).

Nothing is unpickled. SB3's own ``save``/``load`` (a zip holding cloudpickle payloads) and
``save_replay_buffer`` (a pickle) would run code from a tampered run directory, so the agent is
saved as tensors and JSON only: ``agent.pt`` is the policy's ``state_dict`` (read back with
``torch.load(weights_only=True)``), and the hyperparameters come from the run's own spec; a
checkpoint adds the optimizer's state, the RNG states and the replay buffer as arrays
(``replay.npz``, read with ``allow_pickle=False``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.base import Agent
from uavrl.agents.env_view import EnvView
from uavrl.agents.variants import CONFIG_DIR

from uavrl.core.config import Choice, ListOf, Number
from uavrl.core.errors import ConfigError, FileError, short_repr
from uavrl.core.io import atomic_write_text, atomic_write_with
from uavrl.engine.observation import OBSERVATION_MODES, check_mode
from uavrl.engine.simulator import Simulator

_OWN_KEYS = ("observation", "policy", "net_arch", "torch_threads", "device")


def load_defaults(name: str) -> dict[str, Any]:
    """The shipped hyperparameters of ``name`` (``dqn`` or ``ppo``)."""
    from uavrl.core.safe_yaml import read_mapping

    return read_mapping(CONFIG_DIR / f"{name}.yaml", f"{name} hyperparameter file")


_UNIT = Number(0.0, 1.0)
_COMMON_CHECKS: dict[str, Any] = {
    "observation": Choice(OBSERVATION_MODES),
    "policy": Choice(("MlpPolicy",)),
    "net_arch": ListOf(Number(1, 4096, integer=True), 0, 16),
    "torch_threads": Number(1, 1024, integer=True),
    "device": Choice(("cpu", "cuda", "auto")),  # resolved by agents.devices.resolve_device
    "learning_rate": Number(0.0, 1.0, low_open=True),
    "gamma": _UNIT,
    "max_grad_norm": Number(0.0, 1e6, low_open=True),
}
DQN_CHECKS: dict[str, Any] = {
    **_COMMON_CHECKS,
    "buffer_size": Number(1, 2_000_000, integer=True),
    "learning_starts": Number(0, 10**9, integer=True),
    "batch_size": Number(1, 65_536, integer=True),
    "tau": Number(0.0, 1.0, low_open=True),
    "train_freq": Number(1, 10**6, integer=True),
    "gradient_steps": Number(1, 10_000, integer=True),
    "target_update_interval": Number(1, 10**9, integer=True),
    "exploration_fraction": _UNIT,
    "exploration_initial_eps": _UNIT,
    "exploration_final_eps": _UNIT,
}
PPO_CHECKS: dict[str, Any] = {
    **_COMMON_CHECKS,
    "n_steps": Number(2, 10**6, integer=True),
    "batch_size": Number(2, 10**6, integer=True),
    "n_epochs": Number(1, 1000, integer=True),
    "gae_lambda": _UNIT,
    "clip_range": Number(0.0, 1.0, low_open=True),
    "ent_coef": Number(0.0, 1.0),
    "vf_coef": Number(0.0, 1000.0),
}
AGENT_FILE_FORMAT = "uavrl-sb3-policy-1"


class SB3Agent(Agent):
    """Common part of the SB3 agents."""

    algorithm_name: ClassVar[str]  # the SB3 class, imported on first use (SB3 pulls in torch)
    file_suffix = ".pt"
    exact_resume: ClassVar[str | None] = (
        "continues from its last checkpoint with no episode lost or doubled, but not bit-exact: "
        "SB3 keeps the rollout it is collecting (PPO) and the environment's step in memory only, "
        "so the episodes after the checkpoint differ from an uninterrupted run's (docs/usage.md)"
    )
    """None where a resumed run repeats the uninterrupted one exactly; else what differs."""

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        import torch
        from stable_baselines3.common.vec_env import VecMonitor

        from uavrl.envs.sb3_vecenv import UAVVecEnv

        self.observation_mode = check_mode(self.params["observation"])
        from uavrl.agents.devices import resolve_device

        if self.params["torch_threads"] is not None:
            torch.set_num_threads(int(self.params["torch_threads"]))
        self.device = resolve_device(str(self.params["device"]))
        faced: Any = simulator
        if isinstance(simulator, EnvView):  # the learning track: the batch of one behind its view
            faced = simulator.batch_of(
                tuple(dict.fromkeys(("position", self.observation_mode))), rate_loss=True
            )
        self.venv = VecMonitor(UAVVecEnv(faced, self.observation_mode, start=self.start_phase()))
        self.venv.seed(self.seed)
        kwargs = {k: v for k, v in self.params.items() if k not in _OWN_KEYS}
        try:
            self.model = self.algorithm(
                self.params["policy"],
                self.venv,
                seed=self.seed,
                device=self.device,
                verbose=0,
                policy_kwargs={"net_arch": list(self.params["net_arch"])},
                **kwargs,
            )
        except (TypeError, ValueError, AssertionError) as exc:
            why = short_repr(str(exc), 100)
            raise ConfigError(f"agents.{self.name}", kwargs, f"valid {self.name} arguments ({why})") from None
        self._tb_format: Any = None

    def start_phase(self) -> Any:
        """What plays the start of every training episode before the policy acts (None: nothing;
        see ``uavrl.agents.centre_start``)."""
        return None

    @property
    def algorithm(self) -> type:
        import stable_baselines3

        return getattr(stable_baselines3, self.algorithm_name)

    def set_log_dir(self, path: str | Path) -> None:
        """Send SB3's own TensorBoard tags to ``path/sb3``, purging any step after the current one
        (what a killed run wrote after its last checkpoint)."""
        from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat
        from torch.utils.tensorboard import SummaryWriter

        class _Purging(TensorBoardOutputFormat):
            def __init__(self, folder: str, purge_step: int | None) -> None:  # noqa: D107
                self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
                self._is_closed = False

        super().set_log_dir(path)
        folder = str(Path(path) / "sb3")
        steps = int(self.model.num_timesteps)
        self._tb_format = _Purging(folder, steps + 1)
        self.model.set_logger(Logger(folder, [self._tb_format]))

    def train(self) -> None:
        """SB3 owns the loop: its callback ends each of the template's episodes
        (:meth:`Agent.end_episode`) and stops SB3 at the end of the requested one."""
        from stable_baselines3.common.callbacks import BaseCallback

        agent = self

        class _Episodes(BaseCallback):
            def _on_step(self) -> bool:
                info = self.locals["infos"][0]
                if "uavrl_episode" not in info:
                    return True
                loss = float(info["uavrl_tbs_rate_loss"]["mean_loss_fraction"])
                epsilon = float(getattr(self.model, "exploration_rate", float("nan")))
                return agent.end_episode(info["uavrl_episode"], loss, epsilon)

        battery = self.simulator.config.uav.battery_steps
        # SB3's schedules run over total_timesteps: give it the whole budget's upper bound
        budget = max(self.total_episodes or self._target, self._target) * battery * self.simulator.n_uavs
        self.model.learn(
            total_timesteps=max(budget - self.model.num_timesteps, 1),
            callback=_Episodes(),
            reset_num_timesteps=self.model.num_timesteps == 0,
            progress_bar=False,
            **self._learn_kwargs(),
        )

    def _learn_kwargs(self) -> dict[str, Any]:
        return {}

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action, dtype=np.int64).reshape(simulator.n_uavs)

    def save(self, path: str | Path) -> None:
        """The policy's tensors (``state_dict``), written atomically with ``torch.save``."""
        import torch

        payload = {"format": AGENT_FILE_FORMAT, "policy": self.model.policy.state_dict()}
        atomic_write_with(path, lambda fh: torch.save(payload, fh))

    def load(self, path: str | Path) -> None:
        """Read :meth:`save`'s file: tensors only (``weights_only=True``), every one checked."""
        state = _load_tensors(path, "agent file")
        policy = state.get("policy")
        _check_state_dict(path, "agent file", policy, self.model.policy.state_dict())
        self.model.policy.load_state_dict(policy)

    def checkpoint(self, path: str | Path) -> None:
        """Policy, optimizer, RNG states and counters (tensors and JSON), and the replay buffer
        (DQN) as arrays, in the directory ``path``."""
        import torch

        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        m = self.model
        if self._tb_format is not None:  # SB3's steps so far are on disk before the commit
            self._tb_format.writer.flush()
        payload = {
            "format": AGENT_FILE_FORMAT,
            "policy": m.policy.state_dict(),
            "optimizer": m.policy.optimizer.state_dict(),
            "torch_rng": torch.get_rng_state(),
        }
        atomic_write_with(path / "state.pt", lambda fh: torch.save(payload, fh))
        np_state = np.random.get_state()
        rng = {
            "np_keys": np.asarray(np_state[1], dtype=np.uint32),
            "np_pos": np.array(np_state[2]),
            "np_gauss": np.array([np_state[3], np_state[4]], dtype=np.float64),
        }
        arrays = dict(rng)
        buffer = getattr(m, "replay_buffer", None)
        if buffer is not None:
            for key in _BUFFER_ARRAYS:
                value = getattr(buffer, key, None)
                if value is not None:
                    arrays[f"buffer_{key}"] = value
            arrays["buffer_pos"] = np.array(buffer.pos)
            arrays["buffer_full"] = np.array(bool(buffer.full))
        atomic_write_with(path / "arrays.npz", lambda fh: np.savez(fh, **arrays))
        state = {
            **self.counters(),
            "num_timesteps": int(m.num_timesteps),
            "n_updates": int(getattr(m, "_n_updates", 0)),
            "n_calls": int(getattr(m, "_n_calls", 0)),
            "episode_num": int(getattr(m, "_episode_num", 0)),
            "exploration_rate": float(getattr(m, "exploration_rate", 0.0)),
            "action_space_rng": m.action_space.np_random.bit_generator.state,
        }
        atomic_write_text(path / "counters.json", json.dumps(state))

    def restore(self, path: str | Path) -> None:
        """Read :meth:`checkpoint`'s directory; nothing in it is unpickled."""
        import torch

        from uavrl.core.loaders import read_json, read_npz

        path = Path(path)
        m = self.model
        state = _load_tensors(path / "state.pt", "checkpoint file")
        _check_state_dict(path / "state.pt", "checkpoint file", state.get("policy"), m.policy.state_dict())
        m.policy.load_state_dict(state["policy"])
        try:
            m.policy.optimizer.load_state_dict(state["optimizer"])
            torch.set_rng_state(state["torch_rng"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise FileError(
                "checkpoint file",
                path / "state.pt",
                f"optimizer or RNG state unreadable ({type(exc).__name__})",
                "a checkpoint written by this agent",
            ) from None
        arrays = read_npz(path / "arrays.npz", "checkpoint file")
        counters = read_json(path / "counters.json", "checkpoint file", dict)
        try:
            np.random.set_state(
                (
                    "MT19937",
                    arrays["np_keys"],
                    int(arrays["np_pos"]),
                    int(arrays["np_gauss"][0]),
                    float(arrays["np_gauss"][1]),
                )
            )
            buffer = getattr(m, "replay_buffer", None)
            if buffer is not None:
                for key in _BUFFER_ARRAYS:
                    own = getattr(buffer, key, None)
                    if own is None:
                        continue
                    saved = arrays[f"buffer_{key}"]
                    if saved.shape != own.shape or saved.dtype != own.dtype or not np.isfinite(saved).all():
                        raise ValueError(f"buffer_{key} has shape {saved.shape} and dtype {saved.dtype}")
                    own[...] = saved
                pos = int(arrays["buffer_pos"])
                if not 0 <= pos <= buffer.buffer_size:
                    raise ValueError("buffer_pos out of range")
                buffer.pos, buffer.full = pos, bool(arrays["buffer_full"])
            self.restore_counters(counters)
            m.num_timesteps = int(counters["num_timesteps"])
            m._n_updates = int(counters["n_updates"])
            if hasattr(m, "_n_calls"):
                m._n_calls = int(counters["n_calls"])
            m._episode_num = int(counters["episode_num"])
            if hasattr(m, "exploration_rate"):
                m.exploration_rate = float(counters["exploration_rate"])
            m.action_space.np_random.bit_generator.state = counters["action_space_rng"]
        except (KeyError, TypeError, ValueError, OverflowError, IndexError) as exc:
            raise FileError(
                "checkpoint",
                path,
                f"inconsistent ({short_repr(str(exc), 80)})",
                "a checkpoint written by this agent for this run",
            ) from None
        if self.log_dir is not None:
            self.set_log_dir(self.log_dir)


_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _load_tensors(path: str | Path, what: str) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` of a file written by the agent, through the one reader
    (:func:`uavrl.core.loaders.read_torch`); one-line errors."""
    from uavrl.core.loaders import read_torch

    state = read_torch(path, what)
    if not isinstance(state, dict) or state.get("format") != AGENT_FILE_FORMAT:
        raise FileError(what, path, "not a uavrl SB3 policy file", f"format {AGENT_FILE_FORMAT!r}")
    return state


def _check_state_dict(path: str | Path, what: str, saved: Any, own: dict[str, Any]) -> None:
    import torch

    if not isinstance(saved, dict) or set(saved) != set(own):
        raise FileError(
            what, path, "tensors of another network", "the policy of this agent's hyperparameters"
        )
    for key, tensor in own.items():
        value = saved[key]
        if not isinstance(value, torch.Tensor) or value.shape != tensor.shape or value.dtype != tensor.dtype:
            raise FileError(what, path, f"{key} has the wrong shape or type", f"shape {tuple(tensor.shape)}")
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise FileError(what, path, f"{key} holds NaN or infinity", "finite weights")


class DQNAgent(SB3Agent):
    """SB3 DQN with one Q-network shared by the UAVs."""

    name = "dqn"
    defaults = load_defaults("dqn")
    param_checks = DQN_CHECKS

    algorithm_name = "DQN"

    def _learn_kwargs(self) -> dict[str, Any]:
        # SB3's off-policy loop writes its rollout tags every log_interval finished sub-env
        # episodes, counted inside one step: the N UAVs' episodes end at the same step, so any
        # other interval than N writes the same step 0 or several times (TensorBoard showed
        # each logged step twice with its default 4 and 8 UAVs)
        return {"log_interval": self.simulator.n_uavs}


class PPOAgent(SB3Agent):
    """SB3 PPO with one actor-critic shared by the UAVs."""

    name = "ppo"
    defaults = load_defaults("ppo")
    param_checks = PPO_CHECKS

    algorithm_name = "PPO"
