"""The agent protocol: what every agent (built in or third-party) provides to the harness.

An agent is built by the registry as ``factory(simulator, params, seed)`` and then:

- ``learn(episodes, on_episode)`` trains for at most ``episodes`` episodes of ``simulator``,
  calling ``on_episode(record)`` after each one with an :class:`EpisodeRecord` (the harness logs
  it to CSV and TensorBoard; returning ``False`` stops training early);
- ``act(observation, simulator)`` gives the greedy (evaluation) joint action, one per UAV;
- ``save(path)`` / ``load(path)`` write and read everything ``act`` needs;
- ``checkpoint(path)`` / ``restore(path)`` (optional) write and read everything needed to resume
  training exactly; agents without them restart training on resume;
- ``plan(total_episodes)`` (optional) learns the whole budget before training starts, since the
  harness calls ``learn`` in chunks (``learn(k)`` means "train until k episodes are done");
- ``set_log_dir(path)`` (optional) is given the run's TensorBoard directory for the agent's own
  tags.

``observation_mode`` names the observation ``act`` wants (see :mod:`uavrl.observation`); the
non-learning baselines also read the simulator itself (privileged information, which is the
point of a baseline).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from uavrl.errors import unknown_key_error
from uavrl.observation import observe
from uavrl.simulator import Simulator


@dataclass
class EpisodeRecord:
    """The metrics of one episode, the same for every agent.

    Attributes:
        episode: 1-based index of the episode in its run (training or evaluation).
        env_steps: joint steps taken so far in the run, this episode's included.
        steps: this episode's steps (battery_steps unless every UE got served first).
        system_reward: sum over steps of r_sys.
        uav_rewards: (N,) sum over steps of each r_n.
        success: every discovered UE served before the battery ran out.
        coverage_final: fraction of the discovered UEs served at the last step.
        coverage_best: the best coverage during the episode.
        tbs_rate_loss: mean relative rate loss UAV interference causes to TBS-served UEs, at the
            last step.
        epsilon: the exploration rate after the episode (NaN where it does not apply).
        wall_time_s: seconds since the run started.
    """

    episode: int
    env_steps: int
    steps: int
    system_reward: float
    uav_rewards: NDArray[np.float64]
    success: bool
    coverage_final: float
    coverage_best: float
    tbs_rate_loss: float
    epsilon: float = float("nan")
    wall_time_s: float = 0.0

    @classmethod
    def from_simulator(
        cls, sim: Simulator, episode: int, env_steps: int, t0: float, epsilon: float = float("nan")
    ) -> EpisodeRecord:
        """The record of the episode ``sim`` has just finished."""
        s = sim.stats
        return cls(
            episode=episode,
            env_steps=env_steps,
            steps=s.steps,
            system_reward=s.system_return,
            uav_rewards=s.uav_returns,
            success=s.success,
            coverage_final=s.coverage,
            coverage_best=s.best_coverage,
            tbs_rate_loss=float(sim.tbs_rate_loss()["mean_loss_fraction"]),
            epsilon=epsilon,
            wall_time_s=time.perf_counter() - t0,
        )


OnEpisode = Callable[[EpisodeRecord], "bool | None"]


class Agent(ABC):
    """Base class of the agents.

    Args:
        simulator: the training simulator (the agent may keep it).
        params: hyperparameters; unknown keys are an error, missing ones take ``defaults``.
        seed: seeds every random choice the agent makes.
    """

    name: ClassVar[str] = "agent"
    observation_mode: ClassVar[str] = "position"
    defaults: ClassVar[dict[str, Any]] = {}
    # the type and range of every hyperparameter (uavrl.config's Number, Choice, Flag, ListOf)
    param_checks: ClassVar[dict[str, Any]] = {}
    file_suffix: ClassVar[str] = ".npz"  # of the file save() writes

    def __init__(self, simulator: Simulator, params: Mapping[str, Any] | None = None, seed: int = 0) -> None:
        self.simulator = simulator
        self.params = merge_params(self.name, self.defaults, params, self.param_checks)
        self.seed = int(seed)

    @abstractmethod
    def learn(self, episodes: int, on_episode: OnEpisode | None = None) -> None:
        """Train for at most ``episodes`` episodes."""

    @abstractmethod
    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        """The greedy joint action (N,) for the current state."""

    def save(self, path: str | Path) -> None:  # noqa: B027 - learning-free agents save nothing
        """Write what ``act`` needs (no-op for agents that learn nothing)."""

    def load(self, path: str | Path) -> None:  # noqa: B027
        """Read what :meth:`save` wrote."""

    def observe(self, simulator: Simulator) -> NDArray[np.float32]:
        """The observation this agent acts on."""
        return observe(simulator, self.observation_mode)

    def reset_episode(self, simulator: Simulator) -> None:  # noqa: B027 - optional hook
        """Called after every reset of ``simulator`` (planning baselines use it)."""

    def plan(self, total_episodes: int) -> None:  # noqa: B027 - optional hook
        """Told the whole training budget before ``learn`` is first called (for schedules), since
        the harness may call ``learn`` in chunks between evaluations and checkpoints."""


def merge_params(
    agent: str,
    defaults: Mapping[str, Any],
    params: Mapping[str, Any] | None,
    checks: Mapping[str, Any] | None = None,
) -> dict:
    """``defaults`` updated with ``params``; unknown keys raise ConfigError with a did-you-mean.

    With ``checks`` (``{name: Number | Choice | Flag | ListOf}``, the config's own field checks),
    every value is type- and range-checked, so that a bad hyperparameter fails before a run
    directory exists.
    """
    from uavrl.config import check_fields

    merged = dict(defaults)
    for key, value in (params or {}).items():
        if key not in defaults:
            raise unknown_key_error(f"agents.{agent}", key, defaults)
        merged[key] = value
    if checks:
        merged.update(
            check_fields(f"agents.{agent}", checks, {k: v for k, v in merged.items() if k in checks})
        )
    return merged


def check_range(
    agent: str,
    params: Mapping[str, Any],
    name: str,
    low: float,
    high: float,
    integer: bool = False,
    low_open: bool = False,
) -> None:
    """Raise ConfigError unless ``params[name]`` is a number in [low, high] (or (low, high])."""
    from uavrl.config import Number

    Number(low, high, low_open=low_open, integer=integer).check(f"agents.{agent}.{name}", params[name])


def run_episode(agent: Agent, sim: Simulator, seed: int | None = None) -> None:
    """Play one greedy episode of ``agent`` on ``sim`` (reset with ``seed``)."""
    sim.reset(seed=seed)
    agent.reset_episode(sim)
    while not sim.done:
        sim.step(agent.act(agent.observe(sim), sim))
