"""The agent template: the base class owns the training loop, the counters, the budget and the records.

An agent is built by the registry as ``factory(simulator, params, seed)``. The harness then calls
the base class's methods; an agent writes only what is its own:

- the unit of work, **collect, then records**: ``collect()`` plays and learns (a rollout and its
  update, or one episode of Q-learning) and returns a :class:`Finished` for every training
  episode that ended in it: one for a sequential learner, up to B for one that steps B
  deployments at once (SB3's split between ``collect_rollouts`` and ``train``). A sequential
  learner writes ``train_episode(simulator)`` instead (play one episode and learn from it; the
  exploration rate after it, NaN where none), which the default ``collect`` turns into its one
  :class:`Finished`. An agent whose library owns the loop (SB3) overrides ``train()`` and calls
  :meth:`Agent.end_episode` after each episode;
- ``act(observation, simulator)``: the greedy (evaluation) joint action, one per UAV;
- ``save(path)`` / ``load(path)``: everything ``act`` needs;
- optionally ``checkpoint(path)`` / ``restore(path)``: everything to resume training exactly
  (:meth:`Agent.counters` and :meth:`Agent.restore_counters` carry the base class's part);
  agents without them restart training on resume (:attr:`Agent.resumable` tells).

What the base class does:

- ``learn(episodes, on_episode, joint_steps=None, uav_steps=None)`` trains until the budget is
  reached: ``episodes`` training episodes in total, or (where given) that many joint steps or UAV
  transitions (a step of N UAVs is N transitions), whichever comes first; the harness calls it in
  chunks between evaluations and checkpoints. It calls ``on_episode(record)`` after each episode
  with an :class:`EpisodeRecord` (returning ``False`` stops training);
- **the budget is exact in episodes**: every episode a collect step finished is recorded and
  counted, in the order the learner gave them, and none past the budget. A batched learner
  finishes episodes in waves (up to B in one collect step); those past the budget are *held*
  (in :meth:`counters`, so in checkpoints too) and recorded first by the next ``learn`` call,
  so the records, their count and the progress never depend on how the harness chunks the run,
  and a resumed run records what the uninterrupted one does. What this costs: the last collect
  step of a run may have trained on up to B - 1 finished episodes (and on the unfinished ones'
  steps) that the run does not record. The step budgets stop at the episode that reaches them;
- the counters ``episode``, ``env_steps`` (joint steps of the recorded episodes), ``uav_steps``
  (their UAV transitions) and ``elapsed_s`` (training wall-clock, summed over every ``learn``
  call, not restarted at each chunk);
- one record factory, :meth:`EpisodeRecord.from_stats`, so every agent reports the same metrics;
- the hooks, declared here with their defaults: ``plan(total_episodes)`` (the whole budget,
  before training; kept as ``total_episodes``), ``reset_episode(simulator)`` (after every reset,
  for planning baselines), ``set_log_dir(path)`` (the run's TensorBoard directory, kept as
  ``log_dir``), ``checkpoint`` / ``restore``.

``observation_mode`` names the observation ``act`` wants (see :mod:`uavrl.engine.observation`).

**Tracks** (:mod:`uavrl.agents.tracks`). ``track`` is a class-level capability the harness reads:
a ``learning``-track agent's ``act`` and ``reset_episode`` are handed the task's published
description (:class:`uavrl.agents.view.TaskView`) in place of the simulator, and its scored
evaluation runs with the evaluation worlds in a worker process
(:mod:`uavrl.experiments.eval_worker`), so its process never holds them. A ``planning``-track
agent (one that reads the model: a planned placement, look-ahead, served counts) declares
``track = Track.PLANNING`` and is handed the simulator. In training too: the harness builds a
learning-track agent on an :class:`~uavrl.agents.env_view.EnvView` of its training world
(:func:`uavrl.agents.registry.make_for_training`), whose world the agent cannot reach, and
``learn`` runs its training sealed (:mod:`uavrl.core.guard`); ``self.simulator`` is then that view
(a batched learner takes ``training_batch(self.simulator, B)``). See docs/tracks.md for what that
does and does not bar.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.env_view import EnvView, observe_env
from uavrl.agents.tracks import (
    Track,
    declares_track,
    is_planning,
    reads_the_simulator,
    reads_the_simulator_error,
)
from uavrl.agents.view import TaskView

from uavrl.core import guard
from uavrl.core.errors import unknown_key_error
from uavrl.core.guard import sealed
from uavrl.engine.simulator import EpisodeStats, Simulator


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
    def from_stats(
        cls,
        stats: EpisodeStats,
        episode: int,
        env_steps: int,
        tbs_rate_loss: float,
        epsilon: float = float("nan"),
        wall_time_s: float = 0.0,
    ) -> EpisodeRecord:
        """The record of an episode from its totals: the one place a record is built."""
        return cls(
            episode=episode,
            env_steps=env_steps,
            steps=stats.steps,
            system_reward=stats.system_return,
            uav_rewards=stats.uav_returns,
            success=stats.success,
            coverage_final=stats.coverage,
            coverage_best=stats.best_coverage,
            tbs_rate_loss=float(tbs_rate_loss),
            epsilon=float(epsilon),
            wall_time_s=wall_time_s,
        )

    @classmethod
    def from_simulator(
        cls, sim: Simulator, episode: int, env_steps: int, t0: float, epsilon: float = float("nan")
    ) -> EpisodeRecord:
        """The record of the episode ``sim`` has just finished (wall time since ``t0``)."""
        loss = sim.tbs_rate_loss()["mean_loss_fraction"]
        return cls.from_stats(sim.stats, episode, env_steps, loss, epsilon, time.perf_counter() - t0)


OnEpisode = Callable[[EpisodeRecord], "bool | None"]


def _json_float(x: float) -> float | None:
    """A float as JSON holds it: None for NaN (strict JSON has no NaN)."""
    return None if np.isnan(x) else float(x)


def _from_json_float(x: float | None) -> float:
    """What :func:`_json_float` wrote, back (a non-number is a TypeError)."""
    if x is None:
        return float("nan")
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"{x!r} is not a number")
    return float(x)


class Finished(NamedTuple):
    """A training episode that a collect step finished, as the learner hands it to the base class.

    Attributes:
        stats: the episode's totals.
        tbs_rate_loss: mean relative rate loss UAV interference caused TBS-served UEs at its end.
        epsilon: the exploration rate after it (NaN where it does not apply).
    """

    stats: EpisodeStats
    tbs_rate_loss: float
    epsilon: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        """The fields as JSON values (for a checkpoint; floats round-trip exactly, NaN as null,
        since strict JSON has no NaN)."""
        st = self.stats
        return {
            "steps": int(st.steps),
            "system_return": _json_float(st.system_return),
            "uav_returns": [_json_float(x) for x in st.uav_returns],
            "coverage": _json_float(st.coverage),
            "best_coverage": _json_float(st.best_coverage),
            "success": bool(st.success),
            "tbs_rate_loss": _json_float(self.tbs_rate_loss),
            "epsilon": _json_float(self.epsilon),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Finished:
        """Read what :meth:`to_json` wrote (a missing or mistyped field is a ValueError)."""
        try:
            stats = EpisodeStats(
                steps=int(data["steps"]),
                system_return=_from_json_float(data["system_return"]),
                uav_returns=np.array([_from_json_float(x) for x in data["uav_returns"]], dtype=np.float64),
                coverage=_from_json_float(data["coverage"]),
                best_coverage=_from_json_float(data["best_coverage"]),
                success=bool(data["success"]),
            )
            return cls(stats, _from_json_float(data["tbs_rate_loss"]), _from_json_float(data["epsilon"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"a held episode is incomplete or damaged ({type(exc).__name__})") from None


class Agent(ABC):
    """Base class of the agents (see the module's docstring for the template).

    Args:
        simulator: the training simulator (the agent may keep it).
        params: hyperparameters; unknown keys are an error, missing ones take ``defaults``.
        seed: seeds every random choice the agent makes.
    """

    name: ClassVar[str] = "agent"
    track: ClassVar[Track] = Track.LEARNING  # planning-track agents are handed the simulator
    observation_mode: ClassVar[str] = "position"
    defaults: ClassVar[dict[str, Any]] = {}
    # the type and range of every hyperparameter (uavrl.core.config's Number, Choice, Flag, ListOf)
    param_checks: ClassVar[dict[str, Any]] = {}
    file_suffix: ClassVar[str] = ".npz"  # of the file save() writes
    # act is a pure function of (observation, view) and reset_episode keeps nothing, so the
    # harness may play evaluation episodes interleaved (uavrl.experiments.eval_worker's lockstep)
    pure_act: ClassVar[bool] = False

    def __init__(self, simulator: Simulator, params: Mapping[str, Any] | None = None, seed: int = 0) -> None:
        self.simulator = simulator
        self.params = merge_params(self.name, self.defaults, params, self.param_checks)
        self.seed = int(seed)
        self.episode = 0  # training episodes done (recorded)
        self.env_steps = 0  # joint steps taken in them
        self.uav_steps = 0  # UAV transitions in them (each joint step of N UAVs is N)
        self.elapsed_s = 0.0  # training wall-clock over every learn() call (s)
        self.total_episodes: int | None = None  # the budget, from plan()
        self.log_dir: Path | None = None  # from set_log_dir()
        self._target = 0  # the episode budget of the learn() call
        self._step_budget: dict[str, int] = {}  # its step budgets: {"env_steps" | "uav_steps": n}
        self._held: list[Finished] = []  # finished past the budget: recorded by the next learn()
        self._stop_asked = False
        self._on_episode: OnEpisode | None = None
        self._clock = 0.0

    # -- the template: the base class's -------------------------------------------------------
    def learn(
        self,
        episodes: int,
        on_episode: OnEpisode | None = None,
        *,
        joint_steps: int | None = None,
        uav_steps: int | None = None,
    ) -> None:
        """Train until the budget: ``episodes`` episodes done in total, or ``joint_steps`` joint
        steps / ``uav_steps`` UAV transitions (where given) reached, whichever comes first;
        ``on_episode(record)`` after each episode."""
        with agent_seal(self):  # the harness's learning-track agents train sealed
            self._target = int(episodes)
            self._step_budget = {
                k: int(v) for k, v in (("env_steps", joint_steps), ("uav_steps", uav_steps)) if v is not None
            }
            if self.budget_reached():
                return
            self._on_episode = on_episode
            self._stop_asked = False
            self._clock = time.perf_counter() - self.elapsed_s  # the clock goes on from the last chunk
            try:
                self.train()
            except AttributeError as exc:  # it asked its env view for what only a simulator has
                if not reads_the_simulator(exc):
                    raise
                declared = declares_track(type(self), Agent)
                raise reads_the_simulator_error(self.name, declared, exc.name) from None

    def budget_reached(self) -> bool:
        """Whether this ``learn`` call's budget (episodes, joint steps, UAV transitions) is reached."""
        if self.episode >= self._target:
            return True
        return any(getattr(self, key) >= n for key, n in self._step_budget.items())

    def train(self) -> None:
        """The loop: :meth:`collect`, then record what it finished, until the budget is reached.

        The episodes held from the last call are recorded first; those a collect step finishes past
        the budget are held for the next call. Override only when a library owns the loop (call
        :meth:`end_episode` after each episode).
        """
        while self._record_held() and not self.budget_reached():
            self._held.extend(self.collect())
            guard.check(self, f"agent {self.name!r}'s collect step")  # a tripwire: bound agents only

    def _record_held(self) -> bool:
        """Record the held episodes up to the budget; False: the harness asked to stop."""
        while self._held and not self.budget_reached():
            done = self._held.pop(0)
            self.end_episode(done.stats, done.tbs_rate_loss, done.epsilon)
            if self._stop_asked:
                return False
        return True

    def collect(self) -> list[Finished]:
        """Play and learn; the training episodes that ended, in order (the unit of work).

        By default one episode of :meth:`train_episode` on the training simulator. A batched
        learner overrides it: one rollout of its B deployments and its update, returning every
        episode the rollout finished (none, when none ended in it).
        """
        sim = self.simulator
        epsilon = self.train_episode(sim)
        return [Finished(sim.stats, sim.tbs_rate_loss()["mean_loss_fraction"], epsilon)]

    def end_episode(self, stats: EpisodeStats, tbs_rate_loss: float, epsilon: float = float("nan")) -> bool:
        """Count the episode just played, hand its record to the harness; False: stop training
        (the harness asked to, or the budget is reached)."""
        self.episode += 1
        self.env_steps += int(stats.steps)
        self.uav_steps += int(stats.steps) * len(stats.uav_returns)
        self.elapsed_s = time.perf_counter() - self._clock
        record = EpisodeRecord.from_stats(
            stats, self.episode, self.env_steps, tbs_rate_loss, epsilon, self.elapsed_s
        )
        keep = self._on_episode(record) if self._on_episode is not None else None
        self._stop_asked = keep is False
        return not self._stop_asked and not self.budget_reached()

    def counters(self) -> dict[str, Any]:
        """The base class's part of a checkpoint: episode, env_steps, uav_steps, elapsed (s), and
        (only when there are any) the held episodes, as JSON values under ``held``."""
        out: dict[str, Any] = {
            "episode": self.episode,
            "env_steps": self.env_steps,
            "uav_steps": self.uav_steps,
            "elapsed": self.elapsed_s,
        }
        if self._held:
            out["held"] = [f.to_json() for f in self._held]
        return out

    def restore_counters(self, state: Mapping[str, Any]) -> None:
        """Set the counters from what :meth:`counters` returned (read back from a file: a count
        that is not a non-negative integer, or an elapsed time that is not a finite number of
        seconds >= 0, is a ValueError and nothing is set). A checkpoint from before
        ``uav_steps`` was counted gives env_steps x N."""
        counts = []
        for key in ("episode", "env_steps", "uav_steps"):
            if key == "uav_steps" and key not in state:
                counts.append(counts[1] * int(self.simulator.n_uavs))
                continue
            value = np.asarray(state[key])
            if value.shape != () or value.dtype.kind not in "iu" or int(value) < 0:
                raise ValueError(f"{key} = {value!r} is not a non-negative integer")
            counts.append(int(value))
        elapsed = np.asarray(state["elapsed"])
        if elapsed.shape != () or elapsed.dtype.kind not in "iuf" or not 0 <= float(elapsed) < np.inf:
            raise ValueError("elapsed is not a finite number of seconds >= 0")
        held = state.get("held", [])
        if not isinstance(held, list):
            raise ValueError("held is not a list of episodes")
        held_episodes = [Finished.from_json(h) for h in held]
        self.episode, self.env_steps, self.uav_steps = counts
        self.elapsed_s = float(elapsed)
        self._held = held_episodes

    def observe(self, simulator: Simulator | EnvView) -> NDArray[np.float32]:
        """The observation this agent acts on (of a simulator, or of the env view a learning-track
        agent trains on)."""
        return observe_env(simulator, self.observation_mode)

    # -- what an agent writes -----------------------------------------------------------------
    def train_episode(self, simulator: Simulator) -> float:
        """Play one training episode of ``simulator`` and learn from it; the exploration rate after.

        Every agent that does not override :meth:`collect` or :meth:`train` writes this.
        """
        raise NotImplementedError(f"agent {self.name!r} writes train_episode(), collect() or train()")

    @abstractmethod
    def act(self, observation: NDArray[np.float32], simulator: Any) -> NDArray[np.int64]:
        """The greedy joint action (N,) for the current state.

        ``simulator``: what the agent's track is handed (:func:`handed`): a
        :class:`~uavrl.agents.view.TaskView` on the learning track, the Simulator on the planning
        track.
        """

    def save(self, path: str | Path) -> None:  # noqa: B027 - learning-free agents save nothing
        """Write what ``act`` needs (no-op for agents that learn nothing)."""

    def load(self, path: str | Path) -> None:  # noqa: B027
        """Read what :meth:`save` wrote."""

    # -- hooks, with their defaults -----------------------------------------------------------
    def plan(self, total_episodes: int) -> None:
        """Told the whole training budget before ``learn`` is first called (for schedules), since
        the harness may call ``learn`` in chunks between evaluations and checkpoints."""
        self.total_episodes = int(total_episodes)

    def reset_episode(self, simulator: Any) -> None:  # noqa: B027 - optional hook
        """Called after every reset with what the track is handed (:func:`handed`)."""

    def set_log_dir(self, path: str | Path) -> None:
        """The run's TensorBoard directory, for the agent's own tags."""
        self.log_dir = Path(path)

    def checkpoint(self, path: str | Path) -> None:
        """Write everything to resume training exactly (agents that can override it)."""
        raise NotImplementedError(f"agent {self.name!r} cannot be resumed")

    def restore(self, path: str | Path) -> None:
        """Read what :meth:`checkpoint` wrote."""
        raise NotImplementedError(f"agent {self.name!r} cannot be resumed")

    @property
    def resumable(self) -> bool:
        """Whether the agent writes checkpoints (overrides :meth:`checkpoint` and :meth:`restore`)."""
        cls = type(self)
        return cls.checkpoint is not Agent.checkpoint and cls.restore is not Agent.restore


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
    from uavrl.core.config import check_fields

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
    from uavrl.core.config import Number

    Number(low, high, low_open=low_open, integer=integer).check(f"agents.{agent}.{name}", params[name])


def agent_seal(agent: Any) -> AbstractContextManager[None]:
    """What the harness runs ``agent``'s own code under: :func:`uavrl.core.guard.sealed` for a
    learning-track agent it built on an env view (:func:`uavrl.agents.registry.make_for_training`
    binds it: ``learn``, ``act``, ``save``, ``checkpoint``, ``restore``, ``plan``), then its
    tripwire (:func:`uavrl.core.guard.check`: the harness's code unchanged, no thread left
    running); nothing for a planning-track agent or one a caller handed a simulator directly. The
    mark is the seal's, not the agent's: nothing the agent sets on itself (its ``track``, its
    ``simulator``) unseals it."""
    return _sealed_and_checked(agent) if guard.is_bound(agent) else nullcontext()


@contextmanager
def _sealed_and_checked(agent: Any) -> Iterator[None]:
    with sealed():
        yield
    guard.check(agent, f"a call of agent {getattr(type(agent), 'name', type(agent).__name__)!r}")


def check_learns_sealed(agent: Any) -> None:
    """Refuse a learning-track agent whose class overrides :meth:`Agent.learn` (where the base
    class seals its training): a ConfigError naming the agent."""
    if isinstance(agent, Agent) and type(agent).learn is not Agent.learn:
        from uavrl.core.errors import ConfigError

        raise ConfigError(
            f"agents.{agent.name}.learn",
            "overridden",
            "the base class's learn on the learning track (it seals training; override train or collect)",
        )


def handed(agent: Agent, sim: Simulator) -> Simulator | TaskView:
    """What ``agent``'s track is handed of ``sim``: the simulator (planning) or its TaskView."""
    return sim if is_planning(agent) else TaskView.of(sim)


def run_episode(agent: Agent, sim: Simulator, seed: int | None = None) -> None:
    """Play one greedy episode of ``agent`` on ``sim`` (reset with ``seed``), in this process.

    A learning-track agent is handed TaskViews (:func:`handed`), but ``sim`` lives in this
    process: for a scored evaluation the harness uses
    :func:`uavrl.experiments.eval_worker.evaluate_isolated` instead.
    """
    sim.reset(seed=seed)
    agent.reset_episode(handed(agent, sim))
    while not sim.done:
        sim.step(agent.act(agent.observe(sim), handed(agent, sim)))
