"""SB3 DQN and PPO on the same 7-action space as the tabular agent.

Every UAV is a sub-env of one :class:`~uavrl.envs.sb3_vecenv.UAVVecEnv`, so one network is
shared by all UAVs (parameter sharing, SB3's idiom for many agents) and each UAV acts in
``Discrete(7)`` on its own observation with its own reward r_n. With ``observation: position``
the network sees exactly the tabular agent's state. Hyperparameters come from
``agents/configs/{dqn,ppo}.yaml`` and can be overridden key by key.

Training length is counted in episodes like every other agent: ``learn(episodes)`` stops SB3 at
the end of the requested episode (``total_timesteps`` is only an upper bound, used by SB3's
schedules). SB3's own TensorBoard tags are written under ``<log_dir>/sb3``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml
from numpy.typing import NDArray

from agents.base import Agent, EpisodeRecord, OnEpisode
from uavrl.errors import ConfigError
from uavrl.io import atomic_path, atomic_write_text
from uavrl.observation import check_mode
from uavrl.simulator import Simulator

CONFIG_DIR = Path(__file__).parent / "configs"
_OWN_KEYS = ("observation", "policy", "net_arch", "torch_threads", "device")


def load_defaults(name: str) -> dict[str, Any]:
    """The shipped hyperparameters of ``name`` (``dqn`` or ``ppo``)."""
    return yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text())


class SB3Agent(Agent):
    """Common part of the SB3 agents."""

    algorithm_name: ClassVar[str]  # the SB3 class, imported on first use (SB3 pulls in torch)
    file_suffix = ".zip"

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        import torch
        from stable_baselines3.common.vec_env import VecMonitor

        from uavrl.envs.sb3_vecenv import UAVVecEnv

        self.observation_mode = check_mode(self.params["observation"])
        from agents.devices import resolve_device

        if self.params["torch_threads"] is not None:
            torch.set_num_threads(int(self.params["torch_threads"]))
        self.device = resolve_device(str(self.params["device"]))
        self.venv = VecMonitor(UAVVecEnv(simulator, self.observation_mode))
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
            raise ConfigError(f"agents.{self.name}", kwargs, f"valid {self.name} arguments ({exc})") from None
        self.episode = 0
        self.env_steps = 0
        self._elapsed = 0.0
        self._log_dir: Path | None = None
        self._total_episodes: int | None = None

    def plan(self, total_episodes: int) -> None:
        self._total_episodes = int(total_episodes)

    @property
    def algorithm(self) -> type:
        import stable_baselines3

        return getattr(stable_baselines3, self.algorithm_name)

    def set_log_dir(self, path: str | Path) -> None:
        """Send SB3's own TensorBoard tags to ``path/sb3``."""
        from stable_baselines3.common.logger import configure

        self._log_dir = Path(path)
        self.model.set_logger(configure(str(self._log_dir / "sb3"), ["tensorboard"]))

    def learn(self, episodes: int, on_episode: OnEpisode | None = None) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        agent = self
        t0 = time.perf_counter() - self._elapsed

        class _Episodes(BaseCallback):
            def _on_step(self) -> bool:
                info = self.locals["infos"][0]
                if "uavrl_episode" not in info:
                    return True
                stats = info["uavrl_episode"]
                agent.episode += 1
                agent.env_steps += stats.steps
                agent._elapsed = time.perf_counter() - t0
                record = EpisodeRecord(
                    episode=agent.episode,
                    env_steps=agent.env_steps,
                    steps=stats.steps,
                    system_reward=stats.system_return,
                    uav_rewards=stats.uav_returns,
                    success=stats.success,
                    coverage_final=stats.coverage,
                    coverage_best=stats.best_coverage,
                    tbs_rate_loss=float(info["uavrl_tbs_rate_loss"]["mean_loss_fraction"]),
                    epsilon=float(getattr(self.model, "exploration_rate", float("nan"))),
                    wall_time_s=agent._elapsed,
                )
                keep = on_episode(record) if on_episode is not None else None
                return keep is not False and agent.episode < episodes

        if self.episode >= episodes:
            return
        battery = self.simulator.config.uav.battery_steps
        # SB3's schedules run over total_timesteps: give it the whole budget's upper bound
        budget = max(self._total_episodes or episodes, episodes) * battery * self.simulator.n_uavs
        self.model.learn(
            total_timesteps=max(budget - self.model.num_timesteps, 1),
            callback=_Episodes(),
            reset_num_timesteps=self.model.num_timesteps == 0,
            progress_bar=False,
        )

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action, dtype=np.int64).reshape(simulator.n_uavs)

    def save(self, path: str | Path) -> None:
        """An SB3 zip (written to a temporary name and renamed)."""
        with atomic_path(path) as tmp:
            self.model.save(str(tmp) + ".zip")
            Path(str(tmp) + ".zip").replace(tmp)

    def load(self, path: str | Path) -> None:
        self.model = self.algorithm.load(str(path), env=self.venv, device=self.device)
        if self._log_dir is not None:
            self.set_log_dir(self._log_dir)

    def checkpoint(self, path: str | Path) -> None:
        """Model, replay buffer (DQN) and counters, in the directory ``path``."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        self.save(path / "model.zip")
        if hasattr(self.model, "replay_buffer") and self.model.replay_buffer is not None:
            with atomic_path(path / "replay.pkl") as tmp:
                self.model.save_replay_buffer(str(tmp))
        state = {
            "episode": self.episode,
            "env_steps": self.env_steps,
            "elapsed": self._elapsed,
            "num_timesteps": int(self.model.num_timesteps),
        }
        atomic_write_text(path / "counters.json", json.dumps(state))

    def restore(self, path: str | Path) -> None:
        path = Path(path)
        self.load(path / "model.zip")
        if hasattr(self.model, "load_replay_buffer") and (path / "replay.pkl").exists():
            self.model.load_replay_buffer(str(path / "replay.pkl"))
        state = json.loads((path / "counters.json").read_text())
        self.episode, self.env_steps = int(state["episode"]), int(state["env_steps"])
        self._elapsed = float(state["elapsed"])
        self.model.num_timesteps = int(state["num_timesteps"])


class DQNAgent(SB3Agent):
    """SB3 DQN with one Q-network shared by the UAVs."""

    name = "dqn"
    defaults = load_defaults("dqn")

    algorithm_name = "DQN"


class PPOAgent(SB3Agent):
    """SB3 PPO with one actor-critic shared by the UAVs."""

    name = "ppo"
    defaults = load_defaults("ppo")

    algorithm_name = "PPO"
