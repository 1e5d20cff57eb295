"""What a learning-track agent is handed in training in place of a simulator: the env API.

:class:`EnvView` (one world, stepped by the agent) and :class:`BatchEnvView` (B copies stepped
together, what the batched learners drive) give what an environment API gives and nothing else:

- reset / step, the observations (every mode of :mod:`uavrl.engine.observation`, and the global
  state a centralised critic sees), the rewards, the done flags, the episode's totals and its TBS
  rate loss;
- the task's published description: the config, the number of UAVs and actions, the flight grid,
  each UAV's area (:class:`uavrl.agents.view.TaskView`), the UAVs' nodes, the layout id and pool.

The world (the :class:`~uavrl.engine.simulator.Simulator`, its backend, model and scenario, or the
:class:`~uavrl.engine.batched.BatchedSimulator`) is built and kept in the frame of a suspended
generator (:func:`_serve`) that only answers the operations listed in ``_OPS``: no attribute,
``__dict__``, closure or method of a view leads to it (a view holds the generator's ``send``
only), and the generator's frame is what :func:`uavrl.core.guard.sealed` refuses while the agent
runs. Everything the agent passes in is turned into plain arrays, numbers or JSON values on the
view's side before the world sees it, so no object of the agent's runs code beside the world;
every exception from the world comes back with no traceback (whose frames would be the world's).

The cost: one generator resume per call (a microsecond or less), and nothing copied that the engine
does not copy already (its step results are fresh arrays; its observations are lent read-only).
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Iterator, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.view import TaskView

from uavrl.core import guard
from uavrl.engine.simulator import EpisodeStats, StepResult
from uavrl.world.grid import N_ACTIONS


def _serve(build: Callable[[], Any], ops: Mapping[str, Callable[..., Any]]) -> Iterator[Any]:
    """The world's frame: builds it, then answers ``(op, args)`` with ``(ok, value)``."""
    world = build()
    del build
    reply: Any = (True, None)
    while True:
        op, args = yield reply
        try:
            reply = (True, ops[op](world, *args))
        except Exception as exc:  # noqa: BLE001 - handed back, without the world's frames
            exc.__traceback__ = None
            exc.__context__ = exc.__cause__ = None
            reply = (False, exc)


guard.harness_code(_serve.__code__)  # the world's code may build worlds while sealed


class _Handle:
    """A view's line to its world: the generator's ``send`` (its frame is the world's)."""

    __slots__ = ("_send",)

    def __init__(self, build: Callable[[], Any], ops: Mapping[str, Callable[..., Any]]) -> None:
        gen = _serve(build, ops)
        next(gen)  # build the world inside its frame
        self._send = gen.send

    def __call__(self, op: str, *args: Any) -> Any:
        ok, value = self._send((op, args))
        if not ok:
            raise value from None
        return value


def _int_actions(actions: Any, shape: tuple[int, ...]) -> NDArray[np.int64]:
    """The agent's actions as a fresh int64 array of ``shape`` (converted on the view's side)."""
    a = np.array(actions, dtype=np.int64, copy=True)
    return a.reshape(shape) if a.size == int(np.prod(shape)) else a


def _plain_stats(st: EpisodeStats) -> EpisodeStats:
    return EpisodeStats(
        steps=int(st.steps),
        system_return=float(st.system_return),
        uav_returns=np.array(st.uav_returns, dtype=np.float64),
        coverage=float(st.coverage),
        best_coverage=float(st.best_coverage),
        success=bool(st.success),
    )


def _plain_result(res: StepResult) -> StepResult:
    return StepResult(
        rewards=np.array(res.rewards, dtype=np.float64),
        system_reward=float(res.system_reward),
        served=np.array(res.served, dtype=np.int64),
        associated=np.array(res.associated, dtype=np.int64),
        terminated=bool(res.terminated),
        truncated=bool(res.truncated),
        moved=np.array(res.moved, dtype=np.bool_),
    )


def _fresh_rng(rng: Any) -> np.random.Generator:
    """A numpy Generator of the harness's with ``rng``'s state (a PCG64 state only)."""
    state = json.loads(json.dumps(rng.bit_generator.state))
    if state.get("bit_generator") != "PCG64":
        raise TypeError("the episode's random start takes a numpy Generator over PCG64")
    out = np.random.Generator(np.random.PCG64())
    out.bit_generator.state = state
    return out


# ----------------------------------------------------------------------------- one world
def _sim_reset(sim: Any, seed: int | None) -> StepResult:
    return _plain_result(sim.reset(seed=seed))


def _sim_start_drawn(sim: Any, rng: np.random.Generator) -> tuple[StepResult, dict[str, Any]]:
    res = sim.start_episode(sim.episode_start(rng))
    return _plain_result(res), rng.bit_generator.state


def _sim_observe(sim: Any, mode: str) -> NDArray[np.float32]:
    from uavrl.engine.observation import observe

    return np.array(observe(sim, mode), dtype=np.float32)


def _sim_global_state(sim: Any) -> NDArray[np.float32]:
    from uavrl.engine.observation import global_state

    return np.array(global_state(sim), dtype=np.float32)


def _sim_published(sim: Any) -> dict[str, Any]:
    return {
        "n_uavs": int(sim.n_uavs),
        "config": sim.config,
        "layouts": tuple(int(k) for k in getattr(sim, "layouts", ())),
    }


def _sim_training_batches(sim: Any) -> list[dict[str, Any]]:
    from uavrl.engine.batched import training_batches

    return json.loads(json.dumps(training_batches(sim)))


def _sim_batch_of(sim: Any, final_modes: tuple[str, ...], rate_loss: bool) -> BatchEnvView:
    from uavrl.engine.batched import BatchedSimulator

    batch = BatchedSimulator.of(sim, final_modes=final_modes, rate_loss=rate_loss, auto_reset=True)
    return BatchEnvView(lambda: batch)


def _sim_batch(sim: Any, n_envs: int, field: str, layout_per_episode: bool, kwargs: dict) -> BatchEnvView:
    from uavrl.engine.batched import BatchedSimulator

    batch = BatchedSimulator.for_training(
        sim, n_envs, field=field, layout_per_episode=layout_per_episode, **kwargs
    )
    return BatchEnvView(lambda: batch)


def _sim_q_learning_episode(
    sim: Any, rng: np.random.Generator, q: Any, qbox: Any, hp: Any, epsilon: float
) -> tuple[float, dict[str, Any], Any]:
    """One episode of the tabular learner's compiled Q-learning in a static world: the start and
    the uniforms drawn from ``rng`` as :meth:`TabularQAgent.train_episode` draws them, the
    project's kernel (:func:`uavrl.agents.tabular.q_learning_episode`, its table updated in
    place); the exploration rate after it, ``rng``'s state and the table."""
    # the project's kernel, never one an agent hands in (imported here in a world's own process)
    q_learning_episode = importlib.import_module("uavrl.agents.tabular").q_learning_episode
    state = sim.start_compiled_episode(sim.episode_start(rng))
    uniforms = rng.random((sim.config.uav.battery_steps, sim.n_uavs, 3))
    _, eps = q_learning_episode(state, q, qbox, uniforms, hp, float(epsilon))
    return float(eps), rng.bit_generator.state, q


# read-only: an agent that could add an entry would be handed the world by it
_SIM_OPS: Mapping[str, Callable[..., Any]] = MappingProxyType(
    {
        "q_learning_episode": _sim_q_learning_episode,
        "static": lambda sim: bool(sim.world.static),
        "reset": _sim_reset,
        "start_drawn": _sim_start_drawn,
        "step": lambda sim, a: _plain_result(sim.step(a)),
        "observe": _sim_observe,
        "global_state": _sim_global_state,
        "view": TaskView.of,
        "stats": lambda sim: _plain_stats(sim.stats),
        "rewards": lambda sim: np.array(sim.rewards, dtype=np.float64),
        "done": lambda sim: bool(sim.done),
        "layout": lambda sim: int(getattr(sim, "layout", -1)),
        "tbs_rate_loss": lambda sim: {k: float(v) for k, v in sim.tbs_rate_loss().items()},
        "published": _sim_published,
        "batch": _sim_batch,
        "batch_of": _sim_batch_of,
        "training_batches": _sim_training_batches,
    }
)


class EnvView:
    """The env API of one training world (a simulator, or a pool of layouts, one per episode).

    Args:
        build: makes the world; called once, inside the world's frame (the caller should keep no
            reference to what it builds).
    """

    __slots__ = ("_call", "n_uavs", "config", "layouts", "n_actions")

    def __init__(self, build: Callable[[], Any]) -> None:
        self._call = _Handle(build, _SIM_OPS)
        self._published()

    def _published(self) -> None:
        """Read the task's published description from the world (also a process view's,
        :mod:`uavrl.agents.env_process`)."""
        published = self._call("published")
        self.n_uavs: int = published["n_uavs"]
        self.config: Any = published["config"]  # the task's config: public
        self.layouts: tuple[int, ...] = published["layouts"]  # the training pool's seeds: public
        self.n_actions = int(N_ACTIONS)

    # -- the episode --------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> StepResult:
        """Start an episode (``seed``: its random draws); the start's result."""
        return self._call("reset", None if seed is None else int(seed))

    def start_episode_drawn(self, rng: np.random.Generator) -> StepResult:
        """Start an episode at a start drawn from ``rng`` (advanced as the simulator's
        ``start_episode(episode_start(rng))`` advances it)."""
        res, state = self._call("start_drawn", _fresh_rng(rng))
        rng.bit_generator.state = state
        return res

    @property
    def static(self) -> bool:
        """Whether the world stays the same during an episode (the task's description)."""
        return self._call("static")

    def q_learning_episode(
        self,
        rng: np.random.Generator,
        q: NDArray[np.float32],
        qbox: NDArray[np.int64],
        hp: Any,
        epsilon: float,
    ) -> float:
        """One compiled episode of the tabular learner in a static world (the project's kernel,
        :func:`uavrl.agents.tabular.q_learning_episode`, run beside the world; ``q`` updated in
        place, ``rng`` advanced as the simulator's path advances it); epsilon after it."""
        arrays = (q, qbox, hp)
        if not all(type(a) is np.ndarray and a.dtype != object for a in arrays):
            raise TypeError("the Q-table, its layout and the hyperparameters are plain numpy arrays")
        eps, state, q_after = self._call("q_learning_episode", _fresh_rng(rng), q, qbox, hp, float(epsilon))
        if q_after is not q:  # updated in another process (uavrl.agents.env_process): copy it back
            q[...] = q_after
        rng.bit_generator.state = state
        return eps

    def step(self, actions: Any) -> StepResult:
        """One joint step: (N,) actions."""
        return self._call("step", _int_actions(actions, (self.n_uavs,)))

    def observe(self, mode: str) -> NDArray[np.float32]:
        """(N, F) the observation in ``mode``."""
        return self._call("observe", str(mode))

    def global_state(self) -> NDArray[np.float32]:
        """The global state a centralised critic sees (:func:`uavrl.engine.observation.global_state`)."""
        return self._call("global_state")

    @property
    def view(self) -> TaskView:
        """The task's published description now (areas, grid, the UAVs' nodes, the step)."""
        return self._call("view")

    @property
    def positions(self) -> NDArray[np.int64]:
        return self.view.positions

    @property
    def masks(self) -> Any:
        return self.view.masks

    @property
    def grid(self) -> Any:
        return self.view.grid

    @property
    def rewards(self) -> NDArray[np.float64]:
        """(N,) r_n of the last step."""
        return self._call("rewards")

    @property
    def done(self) -> bool:
        return self._call("done")

    @property
    def stats(self) -> EpisodeStats:
        """The episode's totals (a copy)."""
        return self._call("stats")

    @property
    def layout(self) -> int:
        """The layout being played (-1: one fixed deployment)."""
        return self._call("layout")

    def tbs_rate_loss(self) -> dict[str, float]:
        """The TBS rate loss at the UAVs' nodes now (:meth:`Simulator.tbs_rate_loss`)."""
        return self._call("tbs_rate_loss")

    def batch(
        self, n_envs: int, field: str = "n_envs", layout_per_episode: bool = False, **kwargs: Any
    ) -> BatchEnvView:
        """B copies of this world stepped together
        (:meth:`uavrl.engine.batched.BatchedSimulator.for_training`'s arguments; ``kwargs``:
        plain values only)."""
        plain = json.loads(json.dumps(kwargs))
        return self._call("batch", int(n_envs), str(field), bool(layout_per_episode), plain)

    def training_batches(self) -> list[dict[str, Any]]:
        """The batches :meth:`batch` built and the layouts their copies played
        (:func:`uavrl.engine.batched.training_batches`: the pool's public layout seeds)."""
        return self._call("training_batches")

    def batch_of(self, final_modes: tuple[str, ...] = ("position",), rate_loss: bool = False) -> BatchEnvView:
        """The batch of one of this world itself (:meth:`BatchedSimulator.of`, restarting by
        itself), keeping the final observations of ``final_modes`` (what the SB3 face steps)."""
        modes = tuple(str(m) for m in final_modes)
        return self._call("batch_of", modes, bool(rate_loss))

    def __repr__(self) -> str:
        return f"EnvView(n_uavs={self.n_uavs})"


# ----------------------------------------------------------------------------- B worlds
def _final_global_states(batch: Any, last: list) -> NDArray[np.float32]:
    return batch.final_global_states(last[0])


_BATCH_OPS: Mapping[str, Callable[..., Any]] = MappingProxyType(
    {
        "published": lambda b: {
            "auto_reset": bool(b.auto_reset),
            "final_modes": tuple(b.final_modes),
            "rate_loss": bool(b.rate_loss),
            "n_envs": int(b.n_envs),
            "n_uavs": int(b.n_uavs),
            "n_uavs_each": np.array(b.n_uavs_each, dtype=np.int64),
            "mask": np.array(b.mask, dtype=np.bool_),
        },
        "reset": lambda b, seed: b.reset(seed=seed),
        "step": lambda b, a: b.step(a),  # a BatchStep of fresh arrays
        "observations": lambda b, mode: b.observations(mode),  # lent read-only
        "observations_into": lambda b, mode, out: b.observations_into(mode, out),  # the agent's array
        "global_states": lambda b: np.array(b.global_states(), dtype=np.float32),
        "final_global_states": lambda b, res: np.array(b.final_global_states(res), dtype=np.float32),
        "difference_rewards": lambda b, res: np.array(b.difference_rewards(res), dtype=np.float64),
        "final_observations": lambda b, res, mode: np.array(
            b.final_observations(res, mode), dtype=np.float32
        ),
        "tbs_rate_loss": lambda b, k, positions: {
            key: float(v) for key, v in b.tbs_rate_loss(k, positions).items()
        },
        "final_stats": lambda b, res, k: _plain_stats(b.final_stats(res, k)),
        "final_rate_loss": lambda b, k: {key: float(v) for key, v in b.final_rate_loss(k).items()},
        "snapshot": lambda b: b.snapshot(),
        "restore_snapshot": lambda b, arrays, rng_states: b.restore_snapshot(arrays, rng_states),
    }
)


class BatchEnvView:
    """The env API of B training worlds stepped together (what the batched learners drive):
    reset / step / observations / global states, the masks of real UAVs, the published sizes,
    the TBS rate loss of an ended episode, and the copies' state for a checkpoint (arrays and
    random-generator states, JSON only).

    Args:
        build: makes the :class:`~uavrl.engine.batched.BatchedSimulator`; called once, inside the
            world's frame.
    """

    __slots__ = (
        "_call",
        "_last",
        "n_envs",
        "n_uavs",
        "n_uavs_each",
        "mask",
        "auto_reset",
        "final_modes",
        "rate_loss",
    )
    is_batch_view = True  # what the batched faces (uavrl.envs) step like a batch
    start = None  # no warm start on the learning track

    def __init__(self, build: Callable[[], Any]) -> None:
        self._call = _Handle(build, _BATCH_OPS)
        self._published()

    def _published(self) -> None:
        published = self._call("published")
        self.auto_reset: bool = published["auto_reset"]
        self.final_modes: tuple[str, ...] = published["final_modes"]
        self.rate_loss: bool = published["rate_loss"]
        self.n_envs: int = published["n_envs"]
        self.n_uavs: int = published["n_uavs"]
        self.n_uavs_each: NDArray[np.int64] = published["n_uavs_each"]
        self.mask: NDArray[np.bool_] = published["mask"]
        self._last: Any = None  # the last BatchStep handed out

    def reset(self, seed: int | None = None) -> NDArray[np.float32]:
        return self._call("reset", None if seed is None else int(seed))

    def step(self, actions: Any) -> Any:
        """One joint step of every copy: (B, N_max) actions; the engine's BatchStep."""
        a = np.array(actions, dtype=np.int64, copy=True)
        self._last = self._call("step", a)
        return self._last

    def observations(self, mode: str = "position") -> NDArray[np.float32]:
        """(B, N_max, F) every copy's observation (read-only)."""
        return self._call("observations", str(mode))

    def observations_into(self, mode: str, out: NDArray[np.float32]) -> None:
        """Write every copy's observation into ``out``, the agent's own (B, N_max, F) float32
        array (its rollout buffer); the world writes into it and keeps nothing of it, and the
        agent is lent nothing of the world's."""
        if type(out) is not np.ndarray:  # a subclass could run the agent's code inside the world's call
            raise ValueError(f"out = a {type(out).__name__} is not allowed; allowed: a numpy.ndarray")
        if type(self._call) is _Handle:  # the world in this process writes into the agent's array
            self._call("observations_into", str(mode), out)
        else:  # a world in another process would write into its own copy of the array
            out[...] = self._call("observations", str(mode))

    def global_states(self) -> NDArray[np.float32]:
        return self._call("global_states")

    def final_global_states(self, step: Any) -> NDArray[np.float32]:
        """The global states where the episodes of ``step`` (the last step) ended."""
        return self._call("final_global_states", self._own(step))

    def final_observations(self, step: Any, mode: str = "position") -> NDArray[np.float32]:
        return self._call("final_observations", self._own(step), str(mode))

    def difference_rewards(self, step: Any) -> NDArray[np.float64]:
        """(B, N_max) each UAV's difference reward after ``step`` (the last step): a reward the
        training world computes, as it does r_n (:mod:`uavrl.engine.difference`)."""
        return self._call("difference_rewards", self._own(step))

    def _own(self, step: Any) -> Any:
        """The last step, rebuilt of plain arrays (the agent may have changed its fields)."""
        if step is not self._last or step is None:
            raise ValueError("the final states are read from the batch's last step only")
        from uavrl.engine.batched import BatchStep

        return BatchStep(**{f: np.array(getattr(step, f), copy=True) for f in BatchStep.__slots__})

    def final_stats(self, step: Any, b: int) -> EpisodeStats:
        """The totals of copy ``b``'s episode that ended at ``step`` (the last step)."""
        return self._call("final_stats", self._own(step), int(b))

    def final_rate_loss(self, b: int) -> dict[str, float]:
        return self._call("final_rate_loss", int(b))

    def tbs_rate_loss(self, b: int, positions: Any) -> dict[str, float]:
        """Copy ``b``'s TBS rate loss with its UAVs at ``positions`` (its last nodes)."""
        return self._call("tbs_rate_loss", int(b), np.array(positions, dtype=np.int64, copy=True))

    def snapshot(self) -> tuple[dict[str, NDArray[Any]], list[dict[str, Any]]]:
        return self._call("snapshot")

    def restore_snapshot(self, arrays: dict[str, Any], rng_states: list[dict[str, Any]]) -> None:
        plain = {str(k): np.array(v, copy=True) for k, v in dict(arrays).items()}
        for v in plain.values():
            if v.dtype == object:
                raise TypeError("a snapshot holds numeric arrays only")
        self._call("restore_snapshot", plain, json.loads(json.dumps(rng_states)))

    def __repr__(self) -> str:
        return f"BatchEnvView(n_envs={self.n_envs}, n_uavs={self.n_uavs})"


def training_batch(env: Any, n_envs: int, field: str = "n_envs", **kwargs: Any) -> Any:
    """B copies of a training world to step together: ``env.batch(...)`` for an :class:`EnvView`,
    :meth:`~uavrl.engine.batched.BatchedSimulator.for_training` for a simulator (a planning-track
    agent, a direct caller)."""
    if isinstance(env, EnvView):
        return env.batch(n_envs, field=field, **kwargs)
    from uavrl.engine.batched import BatchedSimulator

    return BatchedSimulator.for_training(env, n_envs, field=field, **kwargs)


def observe_env(env: Any, mode: str) -> NDArray[np.float32]:
    """(N, F) the observation of ``env`` (an :class:`EnvView` or a simulator) in ``mode``."""
    if isinstance(env, EnvView):
        return env.observe(mode)
    from uavrl.engine.observation import observe

    return observe(env, mode)


def global_state_env(env: Any) -> NDArray[np.float32]:
    """The global state of ``env`` (an :class:`EnvView` or a simulator)."""
    if isinstance(env, EnvView):
        return env.global_state()
    from uavrl.engine.observation import global_state

    return global_state(env)
