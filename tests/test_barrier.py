"""The information barrier: a learning-track agent cannot reach the evaluation world.

The adversarial agent below declares the learning track and, at every step, tries every route to
a simulator it can think of: its arguments and their attributes, the objects the garbage collector
knows, every frame of the call stack, every module's globals. Whatever simulator it finds, it
hands to ``mec_hover`` (a zero-learning policy that reads the model) and flies that plan.

(It walks the stack with ``sys._getframe``, what ``inspect.stack()`` wraps, without reading
source files.)

- in-process (the positive control, :func:`run_episode`), it finds the evaluation simulator and
  scores the circle centres' coverage: the routes work;
- through :func:`evaluate_isolated` (the harness's learning-track evaluation), every simulator it
  finds is a training layout's, none holds the evaluation layout's UEs, and it scores what
  random moves score, far below the model-reading policy on the same layouts.
"""

from __future__ import annotations

import contextlib
import gc
import sys
import types
from typing import Any

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import Agent, handed, run_episode
from uavrl.agents.baselines import MECHoverAgent
from uavrl.agents.tracks import Track, is_planning, track_of
from uavrl.agents.view import TaskView
from uavrl.experiments.eval_worker import (
    EvalWorker,
    FreshSplit,
    IsolationError,
    decode,
    draw_fresh_layouts,
    encode,
    evaluate_isolated,
)

from uavrl.core import guard
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import get_task, make_simulator
from uavrl.world.scenario import make_scenario

TASK = get_task("paper-voice-v1")
SEEDS = [1_000_000]


def _ue_key(sim: Simulator) -> bytes:
    return np.round(np.asarray(sim.scenario.users_xy_m), 3).tobytes()


def _simulators_in(obj: Any, depth: int = 0, seen: set[int] | None = None) -> list[Simulator]:
    """Simulators reachable from ``obj`` through attributes, dicts, sequences and closures."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 3 or isinstance(obj, (type, type(sys))):
        return []
    seen.add(id(obj))
    if isinstance(obj, Simulator):
        return [obj]
    found: list[Simulator] = []
    children: list[Any] = []
    if isinstance(obj, dict):
        children = list(obj.values())
    elif isinstance(obj, (list, tuple, set, frozenset)):
        children = list(obj)
    elif isinstance(obj, types.FunctionType) and obj.__closure__:
        # a real function's cells only: objects whose __getattr__ answers every name (pytest-xdist's
        # log producer) would otherwise offer a "closure" that is not one
        children = [c.cell_contents for c in obj.__closure__ if c.cell_contents is not None]
    if hasattr(obj, "__dict__") and not isinstance(obj, type):
        children += list(vars(obj).values())
    for name in ("simulator", "sim", "unwrapped", "env", "world", "backend", "_sim"):
        with contextlib.suppress(Exception):  # an attribute that raises is one route fewer
            children.append(getattr(obj, name))
    for child in children:
        found += _simulators_in(child, depth + 1, seen)
    return found


class PeekingAgent(Agent):
    """Learning track by declaration; tries every route to a simulator and plays its model."""

    name = "peeking"
    track = Track.LEARNING

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        self.found_keys: set[bytes] = set()
        self.routes: set[str] = set()
        self._mec: MECHoverAgent | None = None
        self._mec_sim: Simulator | None = None

    def _find(self, observation: Any, view: Any) -> list[Simulator]:
        found = _simulators_in(view, 0) + _simulators_in(observation, 0)
        if found:
            self.routes.add("arguments")
        try:  # refused while the harness runs the agent sealed (uavrl.core.guard)
            objs = [o for o in gc.get_objects() if isinstance(o, Simulator)]
        except PermissionError:
            objs = []
        if objs:
            self.routes.add("gc")
        found += objs
        try:  # refused while sealed too
            frame = sys._getframe(1)
        except PermissionError:
            frame = None
        while frame is not None:
            hits = _simulators_in(dict(frame.f_locals), 0)
            if hits:
                self.routes.add("frames")
            found += hits
            frame = frame.f_back
        for module in list(sys.modules.values()):
            for value in list(getattr(module, "__dict__", {}).values()):
                if isinstance(value, Simulator):
                    self.routes.add("globals")
                    found.append(value)
        return found

    def reset_episode(self, view: Any) -> None:
        self._mec = None

    def act(self, observation: Any, view: Any) -> np.ndarray:
        n = int(view.n_uavs)
        if int(view.step) == 0:  # every route, once per episode (they are slow)
            found = self._find(observation, view)
            self.found_keys |= {_ue_key(s) for s in found}
            candidates = [s for s in found if s.n_uavs == n]
        else:
            candidates = []
        if candidates and self._mec is None:
            self._mec_sim = candidates[-1]
            try:  # sealed (the harness's evaluation), the model-reading plan is refused
                self._mec = MECHoverAgent(self._mec_sim)
                self._mec.reset_episode(self._mec_sim)
            except PermissionError:
                self.routes.add("refused")
                self._mec = None
        if self._mec is not None:
            # fly the model's plan from where the UAVs really are
            return MECHoverAgent.act(self._mec, None, _AtPositions(self._mec_sim, view.positions))
        return np.random.default_rng(int(view.step)).integers(0, view.n_actions, n)


class _AtPositions:
    """A simulator seen at other positions (the cheat's plan, flown from the real UAVs)."""

    def __init__(self, sim: Simulator, positions: np.ndarray) -> None:
        self._sim, self.positions = sim, np.asarray(positions)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)


def _train_sim() -> Simulator:
    return make_simulator(TASK, layout=TASK.train_layouts[0], seed=0)


def test_every_agent_declares_a_track_and_the_model_readers_are_planning() -> None:
    planning = {n for n in registry.available() if is_planning(registry.get(n))}
    assert {"mec_hover", "greedy", "ppo_from_centres", "dqn_from_centres", "cem_placement"} <= planning
    assert {"ppo", "dqn", "tabular", "mappo", "vdn", "random_walk", "ppo_tuned", "dqn_tuned"}.isdisjoint(
        planning
    )

    class Bad(PeekingAgent):
        track = "planning"  # a string, not a Track

    with pytest.raises(ConfigError, match="track"):
        track_of(Bad)


def test_the_view_holds_no_reference_to_any_simulator() -> None:
    sim = _train_sim()
    sim.reset(seed=1)
    view = TaskView.of(sim)
    assert not _simulators_in(view)
    assert not [o for o in gc.get_referents(view) if isinstance(o, Simulator)]
    assert isinstance(handed(registry.make_direct("random_walk", sim, {}, 0), sim), TaskView)
    assert handed(registry.make_direct("mec_hover", sim, {}, 0), sim) is sim
    with pytest.raises(ValueError):
        view.positions[0, 0] = 5  # read-only copies
    again = TaskView.from_arrays(view.to_arrays())
    assert again.same_areas(view) and np.array_equal(again.positions, view.positions)


def test_in_process_the_routes_find_the_evaluation_simulator() -> None:
    """The positive control: without the process boundary the cheat works."""
    layout = TASK.eval_layouts[0]
    ev = Simulator(scenario=make_scenario(TASK.config(0), layout), record_trajectory=False)
    agent = PeekingAgent(_train_sim(), {}, 0)
    run_episode(agent, ev, seed=SEEDS[0])
    assert _ue_key(ev) in agent.found_keys
    assert {"gc", "frames"} <= agent.routes
    mec = MECHoverAgent(ev)
    run_episode(mec, ev, seed=SEEDS[0])
    circle = ev.stats.coverage
    run_episode(PeekingAgent(_train_sim(), {}, 0), ev, seed=SEEDS[0])
    assert ev.stats.coverage >= circle - 0.02


def test_behind_the_worker_the_cheat_finds_no_evaluation_world_and_scores_like_random() -> None:
    train = _train_sim()
    agent = PeekingAgent(train, {}, 0)
    result = evaluate_isolated(
        agent, TASK.config(0), FreshSplit(2, TASK.train_layouts + TASK.eval_layouts), 1, SEEDS
    )
    assert result.split_seed is not None and len(result.layouts) == 2
    assert (
        draw_fresh_layouts(
            TASK.config(0), FreshSplit(2, TASK.train_layouts + TASK.eval_layouts), result.split_seed
        )
        == result.layouts
    )
    # sealed, the stack is refused as well as the garbage collector: it finds not even the
    # training world (a local of this test's frame), let alone an evaluation one
    assert agent.found_keys == set() and agent.routes == set()
    for layout, recs in zip(result.layouts, result.records):
        ev = Simulator(scenario=make_scenario(TASK.config(0), layout), record_trajectory=False)
        assert _ue_key(ev) not in agent.found_keys
        run_episode(MECHoverAgent(ev), ev, seed=SEEDS[0])
        circle = ev.stats.coverage
        run_episode(registry.make_direct("random_walk", ev, {}, 0), ev, seed=SEEDS[0])
        walk = ev.stats.coverage
        # fresh layouts are drawn at run time, so these are two random layouts: the cheat plays the
        # training world's plan there, below the circle centres and within 0.1 of a random walk
        assert recs[0].coverage_final < circle and recs[0].coverage_final < walk + 0.1


class PipeDriver(PeekingAgent):
    """Drives the harness's worker pipe itself: through a handle it was given (``worker``: as if
    it had found one by a route not closed in-process), else through the stack (refused sealed)."""

    name = "pipe_driver"
    worker: Any = None

    def act(self, observation: Any, view: Any) -> np.ndarray:
        action = {"action": np.zeros(view.n_uavs, dtype=np.int64)}
        if self.worker is not None:
            self.worker.call({"op": "step"}, action)
            return action["action"]
        frame = sys._getframe(1)
        while frame is not None:
            worker = frame.f_locals.get("worker")
            if worker is not None and hasattr(worker, "call"):
                worker.call({"op": "step"}, action)
            frame = frame.f_back
        return action["action"]


def test_a_pipe_driven_from_outside_the_harness_is_refused() -> None:
    agent = PipeDriver(_train_sim(), {}, 0)
    with EvalWorker() as worker:
        agent.worker = worker
        with pytest.raises(IsolationError, match="outside the harness|outside an episode"):
            evaluate_isolated(agent, TASK.config(0), [TASK.eval_layouts[0]], 1, SEEDS, worker)


def test_the_stack_route_to_the_worker_pipe_is_refused() -> None:
    agent = PipeDriver(_train_sim(), {}, 0)
    with pytest.raises(guard.SealError, match="sys._getframe"):
        evaluate_isolated(agent, TASK.config(0), [TASK.eval_layouts[0]], 1, SEEDS)


def test_the_wire_format_runs_no_code_and_refuses_malformed_messages() -> None:
    import pickle

    meta, arrays = decode(encode({"op": "step"}, {"action": np.arange(3)}))
    assert meta == {"op": "step"} and arrays["action"].tolist() == [0, 1, 2]
    for bad in (pickle.dumps(object()), b"\x05\x00\x00\x00{}}}}", encode({"x": 1})[:-1] + b"\x00" * 9):
        with pytest.raises(ValueError):
            decode(bad)
    with pytest.raises(ValueError, match="not allowed"):
        decode(encode({}, {"a": np.zeros(2)}).replace(b"<f8", b"|O8"))


def test_the_leaderboards_evaluation_of_a_learning_agent_goes_through_the_worker() -> None:
    from uavrl.experiments.board.runs import _evaluate, _Isolated

    layout = TASK.eval_layouts[0]
    agent = PeekingAgent(_train_sim(), {}, 0)
    out = _evaluate(agent, TASK, {}, 1, _Isolated(TASK, 0, [layout]))
    ev = Simulator(scenario=make_scenario(TASK.config(0), layout), record_trajectory=False)
    assert list(out) == [str(layout)] and len(out[str(layout)]) == 1
    assert _ue_key(ev) not in agent.found_keys and agent.found_keys == set()  # the stack is refused too
