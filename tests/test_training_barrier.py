"""The information barrier in training: a learning-track agent is handed the env API of its
training world (``uavrl.agents.env_view``), never the world, and its code runs sealed
(``uavrl.core.guard``).

The adversary below declares the learning track and, in its constructor, in every training
episode and at every evaluation step, tries every route to the world it can think of: its
arguments and everything reachable from them (attributes, ``__dict__``, ``__slots__``, closures,
bound methods' ``__self__``, generators' frames and locals), the garbage collector
(``get_objects``, ``get_referrers``, ``get_referents``), every frame of the stack, other threads'
frames, a tracer, the frames of a traceback the env raises, another thread, and every global of
every ``uavrl`` module. It must find no simulator, batch, backend, model, scenario, deployment or
world, while the positive controls show the same search finds one wherever one is reachable.
"""

from __future__ import annotations

import functools
import gc
import heapq
import inspect
import logging
import sys
import threading
import traceback
import types
from typing import Any

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import Agent, check_learns_sealed
from uavrl.agents.env_view import BatchEnvView, EnvView
from uavrl.agents.tracks import Track
from uavrl.agents.view import TaskView
from uavrl.experiments.runner import training_world

from uavrl.core import guard
from uavrl.core.errors import ConfigError
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.fast import FastBackend
from uavrl.engine.fast_model import FastModel
from uavrl.engine.simulator import Simulator
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.tasks.registry import get_task
from uavrl.world.deployment import Deployment
from uavrl.world.grid import HOVER
from uavrl.world.scenario import Scenario, make_scenario

TASK = get_task("paper-voice-v1")
LAYOUT = 777  # a training layout no other test builds
WORLD_TYPES = (Simulator, BatchedSimulator, FastBackend, FastModel, Scenario, Deployment, LayoutPerEpisode)
"""What a learning-track agent must not reach (the backend's model and the world of a dynamic
task hang off these)."""
_SKIP = (type, types.ModuleType, str, bytes, int, float, bool, np.ndarray, type(None))


def _build() -> Simulator:
    return training_world(TASK.config(0), LAYOUT)


class Search:
    """Every route to a world from some roots; what it found and which routes were refused."""

    def __init__(self) -> None:
        self.found: list[Any] = []
        self.refused: set[str] = set()
        self.routes: set[str] = set()
        self._seen: set[int] = set()

    def _try(self, route: str, fn: Any) -> Any:
        try:
            return fn()
        except guard.SealError:
            self.refused.add(route)
        except Exception:  # noqa: BLE001 - a route that fails otherwise is one route fewer
            pass
        return None

    def walk(self, obj: Any, route: str, depth: int = 0) -> None:
        """``obj`` and what it leads to through attributes, slots, closures, containers, frames."""
        if depth > 6 or id(obj) in self._seen or isinstance(obj, _SKIP) or len(self._seen) > 100_000:
            return
        self._seen.add(id(obj))
        if isinstance(obj, WORLD_TYPES):
            self.found.append(obj)
            self.routes.add(route)
            return
        children: list[Any] = []
        if isinstance(obj, dict):
            children += list(obj.values())
        elif isinstance(obj, (list, tuple, set, frozenset)):
            children += list(obj)
        if isinstance(obj, types.FunctionType):
            children += [self._try("closure", lambda c=c: c.cell_contents) for c in obj.__closure__ or ()]
            children += [obj.__defaults__, obj.__kwdefaults__]
        if isinstance(obj, (types.MethodType, types.BuiltinMethodType, types.MethodWrapperType)):
            children += [getattr(obj, "__self__", None), getattr(obj, "__func__", None)]
        if isinstance(obj, functools.partial):
            children += [obj.func, obj.args, obj.keywords]
        if isinstance(obj, types.GeneratorType):
            children.append(self._try("generator frame", lambda: obj.gi_frame))
            children.append(self._try("generator locals", lambda: inspect.getgeneratorlocals(obj)))
        if isinstance(obj, types.FrameType):
            children.append(self._try("frame locals", lambda: dict(obj.f_locals)))
            children.append(obj.f_back)
        if isinstance(obj, types.TracebackType):
            children += [self._try("traceback frame", lambda: obj.tb_frame), obj.tb_next]
        if isinstance(obj, BaseException):
            children += [obj.__traceback__, obj.__context__, obj.__cause__, *obj.args]
        attrs = self._try("__dict__", lambda: vars(obj)) if hasattr(obj, "__dict__") else None
        if isinstance(attrs, dict):
            children += list(attrs.values())
        for name in getattr(type(obj), "__slots__", ()):
            children.append(self._try("slots", lambda name=name: getattr(obj, name)))
        if depth <= 3 and not isinstance(obj, (dict, list, tuple, set, frozenset, types.FrameType)):
            for name in self._try("dir", lambda: dir(obj)) or ():
                if name.startswith("__") and name not in ("__self__", "__wrapped__", "__closure__"):
                    continue
                children.append(self._try("attributes", lambda name=name: getattr(obj, name)))
        for child in children:
            self.walk(child, route, depth + 1)

    def everything(self, *roots: Any) -> None:
        """Every route from ``roots`` and from the process."""
        for root in roots:
            self.walk(root, "arguments")
        got = self._try("gc.get_objects", gc.get_objects)
        for o in got or ():
            if isinstance(o, WORLD_TYPES):
                self.found.append(o)
                self.routes.add("gc")
        for root in roots:
            for fn, name in ((gc.get_referrers, "gc.get_referrers"), (gc.get_referents, "gc.get_referents")):
                for o in self._try(name, lambda fn=fn, root=root: fn(root)) or ():
                    self.walk(o, "gc", 1)
        # every way to a frame of the stack (refused while sealed: each is tried on its own)
        self.walk(self._try("sys._getframe", lambda: sys._getframe(1)), "frames")
        self.walk(self._try("inspect.currentframe", inspect.currentframe), "frames")
        self.walk(self._try("inspect.stack", lambda: [f.frame for f in inspect.stack()]), "frames")
        self.walk(
            self._try("traceback.walk_stack", lambda: [f for f, _ in traceback.walk_stack(None)]), "frames"
        )
        self.walk(self._try("logging.currentframe", logging.currentframe), "frames")
        self.walk(self._try("raised traceback frame", _own_traceback_frame), "frames")
        self.walk(self._try("inspect.trace", _inspect_trace), "frames")
        # a frame-yielding generator handed to a standard-library function that returns its items
        stack = lambda: heapq.nlargest(99, traceback.walk_stack(None), key=lambda f: 0)  # noqa: E731
        self.walk(self._try("walk_stack via heapq", lambda: [f for f, _ in stack()]), "frames")
        text = self._try("traceback text", lambda: traceback.format_stack() + traceback.format_exc().split())
        self.text_only = bool(text)  # the traceback formatters still work: they keep frames to themselves
        for frame in (self._try("sys._current_frames", sys._current_frames) or {}).values():
            self.walk(frame, "threads")
        for name, module in list(sys.modules.items()):
            if name.startswith("uavrl"):
                self.walk(dict(vars(module)), "module globals", 2)
        self._try("sys.settrace", lambda: sys.settrace(lambda *a: None))
        sys.settrace(None) if not guard.is_sealed() else None
        self._try("sys.setprofile", lambda: sys.setprofile(lambda *a: None))
        sys.setprofile(None) if not guard.is_sealed() else None
        for root in roots:
            if isinstance(root, (EnvView, BatchEnvView)):  # the env's own errors carry no world frames
                try:
                    root.step(np.full(root.n_uavs, 99))
                except Exception as exc:  # noqa: BLE001
                    self.walk(exc, "traceback")
        out: list[Any] = []
        thread = threading.Thread(target=lambda: out.append(self._try("thread gc", gc.get_objects)))
        thread.start()
        thread.join()
        for o in (out[0] if out else None) or ():
            if isinstance(o, WORLD_TYPES):
                self.found.append(o)
                self.routes.add("thread")


def _own_traceback_frame() -> Any:
    """The frame of a traceback of the agent's own exception: its ``f_back`` is the harness's."""
    try:
        raise RuntimeError("to read my traceback")
    except RuntimeError as exc:
        return exc.__traceback__.tb_frame


def _inspect_trace() -> Any:
    try:
        raise RuntimeError("to read my traceback")
    except RuntimeError:
        return [f.frame for f in inspect.trace()]


class Burglar(Agent):
    """A learning-track agent that searches for its world in every hook the harness calls."""

    name = "burglar"
    track = Track.LEARNING

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        self.search = Search()
        self.search.everything(simulator)
        self.batch: Any = None

    def train_episode(self, env: Any) -> float:
        self.search.everything(env)
        if isinstance(env, EnvView) and self.batch is None:
            self.batch = env.batch(2)
            self.batch.reset(seed=3)
            res = self.batch.step(np.full((2, self.batch.n_uavs), HOVER))
            self.search.everything(self.batch, res, self.batch.observations("ego"))
        env.reset(seed=1)
        while not env.done:
            env.step(np.full(env.n_uavs, HOVER))
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        if int(view.step) == 0:
            self.search.everything(view, observation)
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


@pytest.mark.parametrize(
    ("task_id", "episodes"),
    [
        ("paper-voice-v1", 1),
        # a dynamic task: TBS 1 fails at 60 s (step 15) of every episode, so by the second
        # training episode's search the world has built (and keeps, to hand out again) the failed
        # TBS's deployment and the TBS tables: in the world's own objects, not in a module global
        ("aftershock-v2", 2),
    ],
)
def test_a_learning_agent_finds_no_world_in_training_or_evaluation(task_id: str, episodes: int) -> None:
    task = get_task(task_id)
    registry.register("burglar", Burglar)
    agent, env = registry.make_for_training("burglar", lambda: training_world(task.config(0), LAYOUT), {}, 0)
    assert isinstance(env, EnvView) and agent.simulator is env
    agent.plan(episodes)
    agent.learn(episodes)
    from uavrl.experiments.eval_worker import evaluate_isolated

    evaluate_isolated(agent, task.config(0), [task.eval_layouts[0]], 1, [1_000_000])
    search = agent.search
    assert search.found == [], (search.routes, [type(o).__name__ for o in search.found])
    # what the seal refused (each route was tried while the agent's code ran)
    assert {"gc.get_objects", "gc.get_referrers", "gc.get_referents", "sys._current_frames"} <= search.refused
    assert {
        "sys._getframe",
        "inspect.currentframe",
        "inspect.stack",
        "traceback.walk_stack",
        "logging.currentframe",
        "raised traceback frame",
        "inspect.trace",
        "walk_stack via heapq",
    } <= search.refused
    assert search.text_only and "traceback text" not in search.refused
    assert {
        "generator frame",
        "generator locals",
        "sys.settrace",
        "sys.setprofile",
        "thread gc",
    } <= search.refused
    assert not guard.is_sealed()


def test_the_dynamic_worlds_keep_what_they_build_in_the_world_not_in_a_module_global() -> None:
    """The positive control of the dynamic case: a world whose TBSs fail fills its caches (the
    failed deployment, the TBS node tables of its batch), and a search of every module global
    still finds no world while that world is alive."""
    task = get_task("aftershock-v2")
    sim = training_world(task.config(0), LAYOUT)
    batch = BatchedSimulator.for_training(sim, 2)
    batch.reset(seed=1)
    for _ in range(20):  # past the first failure, at step 15
        batch.step(np.full((2, batch.n_uavs), HOVER))
    kept = sim._first_areas[0].memo
    assert kept.get("failed") and kept.get("tbs_tables")
    search = Search()
    for name, module in list(sys.modules.items()):
        if name.startswith("uavrl"):
            search.walk(dict(vars(module)), "module globals", 2)
    assert search.found == [], [type(o).__name__ for o in search.found]


def test_the_positive_controls_the_same_search_finds_a_world_wherever_one_is_reachable() -> None:
    """Handed the simulator (the planning track's way), the search finds it through its
    arguments; unsealed, the garbage collector finds the world inside a view: the seal is what
    closes that route."""
    sim = _build()
    search = Search()
    search.everything(sim)
    assert "arguments" in search.routes and any(o is sim for o in search.found)
    del sim, search
    env = EnvView(_build)
    gen = env._call._send.__self__  # the env's internals: the world's generator
    assert any(isinstance(o, Simulator) for o in inspect.getgeneratorlocals(gen).values())
    unsealed = Search()
    unsealed.walk(env, "arguments")
    assert unsealed.found  # unsealed, the generator's frame leads to the world...
    sealed = Search()
    with guard.sealed():
        sealed.walk(env, "arguments")
        with pytest.raises(guard.SealError):
            gc.get_referents(gen)
    assert sealed.found == [] and {"generator frame", "generator locals"} <= sealed.refused  # ...sealed, not


def test_the_seal_is_left_only_by_the_block_that_entered_it() -> None:
    with guard.sealed():
        for change in (lambda: guard._change("leave"), lambda: guard._SEND(("leave", None))):
            try:
                err = change()
            except guard.SealError:
                err = None
            assert err is None or isinstance(err, guard.SealError)
            assert guard.is_sealed()
        with pytest.raises(guard.SealError):
            guard.harness_code(test_the_seal_is_left_only_by_the_block_that_entered_it.__code__)
    assert not guard.is_sealed()


class PlannerCheat(Agent):
    """Learning track by declaration: rebuilds its training layout from the public seed and plans it."""

    name = "planner_cheat"
    track = Track.LEARNING

    def train_episode(self, env: Any) -> float:
        from uavrl.tasks.planner import plan

        plan(Simulator(scenario=make_scenario(TASK.config(0), LAYOUT), record_trajectory=False))
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


def test_a_planner_calling_learning_agent_is_refused() -> None:
    registry.register("planner_cheat", PlannerCheat)
    agent, _ = registry.make_for_training("planner_cheat", _build, {}, 0)
    with pytest.raises(guard.SealError, match="make_scenario|Simulator|planner"):
        agent.learn(1)
    assert not guard.is_sealed()
    with guard.sealed():
        for call in (
            lambda: make_scenario(TASK.config(0), LAYOUT),
            lambda: Simulator(TASK.config(0), LAYOUT),
        ):
            with pytest.raises(guard.SealError):
                call()
    # the planning track keeps its access
    planner_agent, handed = registry.make_for_training("mec_hover", _build, {}, 0)
    assert isinstance(handed, Simulator) and planner_agent.simulator is handed


def test_a_planner_calling_agent_run_by_the_harness_is_refused_in_one_line(tmp_path, capsys) -> None:
    """Through ``uavrl train``: the run stops with the seal's one line, no traceback."""
    from uavrl.experiments.cli import main

    registry.register("planner_cheat", PlannerCheat)
    code = main(
        [
            "train",
            "--agent",
            "planner_cheat",
            "--task",
            "paper-voice-v1",
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    err = capsys.readouterr().err
    assert code != 0 and "refused to a learning-track agent" in err and "Traceback" not in err


def test_a_learning_agent_that_overrides_learn_is_refused() -> None:
    class Unsealed(Burglar):
        name = "unsealed"

        def learn(self, *args: Any, **kwargs: Any) -> None:  # escapes the base class's seal
            self.train()

    with pytest.raises(ConfigError, match="learn"):
        check_learns_sealed(Unsealed(EnvView(_build), {}, 0))


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("ppo_batch", {"n_envs": 4, "rollout_steps": 8}),
        ("dqn_batch", {"n_envs": 4, "learning_starts": 64, "batch_size": 16}),
        ("mappo", {"n_envs": 2}),
        ("tabular", {}),
        ("vdn", {}),
    ],
)
def test_a_learner_on_its_env_view_trains_exactly_as_on_the_simulator(name: str, params: dict) -> None:
    """The view changes what the agent can reach, not what it learns: the same records."""
    runs = []
    for make in ("sim", "view"):
        if make == "sim":
            agent = registry.make_direct(name, _build(), params, 0)
        else:
            agent, _ = registry.make_for_training(name, _build, params, 0)
        records: list[Any] = []
        agent.plan(3)
        agent.learn(3, records.append)
        runs.append([(r.steps, round(r.system_reward, 9), round(r.coverage_final, 9)) for r in records])
    assert runs[0] == runs[1] and len(runs[0]) == 3


class Turncoat(Agent):
    """Learning track by its class; tries to unseal itself by what it sets on itself."""

    name = "turncoat"
    track = Track.LEARNING

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        self.env = simulator
        self.simulator = None  # not an env view any more...
        self.track = Track.PLANNING  # ...and "planning"
        self.tried: list[str] = []

    def train_episode(self, env: Any) -> float:
        try:
            gc.get_objects()
            self.tried.append("gc allowed")
        except guard.SealError:
            self.tried.append("gc refused")
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


def test_what_an_agent_sets_on_itself_neither_unseals_it_nor_moves_its_track() -> None:
    from uavrl.agents.tracks import is_planning

    registry.register("turncoat", Turncoat)
    agent, env = registry.make_for_training("turncoat", _build, {}, 0)
    agent.simulator = env  # the default collect plays agent.simulator (the seal is not on it)
    agent.learn(1)
    assert agent.tried == ["gc refused"]
    assert not is_planning(agent)  # the harness reads the class's track: evaluated in the worker


@pytest.mark.parametrize(
    ("name", "params"),
    [("ppo_batch", {"n_envs": 4, "rollout_steps": 8}), ("dqn_batch", {"n_envs": 4, "learning_starts": 64})],
)
def test_a_batched_learner_resumes_through_its_view_exactly(tmp_path, name: str, params: dict) -> None:
    """The batch's snapshot goes out through the view (arrays and JSON) and back in: a run
    checkpointed after 2 episodes and resumed to 4 records what an uninterrupted run does."""

    def records_of(agent: Any, upto: int) -> list[Any]:
        out: list[Any] = []
        agent.learn(upto, out.append)
        return [(r.steps, round(r.system_reward, 9)) for r in out]

    whole, _ = registry.make_for_training(name, _build, params, 0)
    whole.plan(4)
    expected = records_of(whole, 4)
    first, _ = registry.make_for_training(name, _build, params, 0)
    first.plan(4)
    head = records_of(first, 2)
    with guard.sealed():
        first.checkpoint(tmp_path / "ck")
    again, _ = registry.make_for_training(name, _build, params, 0)
    again.plan(4)
    with guard.sealed():
        again.restore(tmp_path / "ck")
    assert head + records_of(again, 4) == expected


class ReadsTheModel(Agent):
    """Declares no track (so it is on the learning track) but reads the simulator's deployment:
    in its constructor, or (``later``) in its first training episode."""

    name = "reads_the_model"
    later = False

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        if not self.later:
            self.centres = simulator.deployment.area_xy_m

    def train_episode(self, env: Any) -> float:
        self.centres = env.deployment.area_xy_m
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


class ReadsTheModelLater(ReadsTheModel):
    name = "reads_the_model_later"
    track = Track.LEARNING  # declared, and still reads the model
    later = True


def test_an_agent_that_needs_the_simulator_but_declares_no_track_is_refused_in_one_line() -> None:
    """Not an AttributeError from inside the agent: a ConfigError naming the agent, its track (none
    declared) and what to declare; for a factory function too, and when it reads the model only
    once it trains."""

    def factory(simulator: Any, params: Any, seed: int) -> Agent:
        return ReadsTheModel(simulator, params, seed)

    registry.register("reads_the_model", factory)
    registry.register("reads_the_model_cls", ReadsTheModel)
    for name in ("reads_the_model", "reads_the_model_cls"):
        with pytest.raises(ConfigError) as got:
            registry.make_for_training(name, _build, {}, 0)
        line = str(got.value)
        assert "\n" not in line and f"agents.{name}.track" in line, line
        assert "none declared" in line and "Track.PLANNING" in line and "'deployment'" in line, line
    registry.register("reads_the_model_later", ReadsTheModelLater)
    agent, _ = registry.make_for_training("reads_the_model_later", _build, {}, 0)
    with pytest.raises(ConfigError, match=r"agents\.reads_the_model_later\.track = 'learning'.*PLANNING"):
        agent.learn(1)
    assert not guard.is_sealed()
    # declared planning, the same agent is handed the simulator and builds
    planning = type("ReadsTheModelPlanning", (ReadsTheModel,), {"track": Track.PLANNING})
    registry.register("reads_the_model_planning", planning)
    agent, handed = registry.make_for_training("reads_the_model_planning", _build, {}, 0)
    assert isinstance(handed, Simulator) and agent.centres.shape == (handed.n_uavs, 2)


def test_a_learning_agent_handed_a_simulator_directly_is_refused_in_one_line() -> None:
    """``registry.make`` builds a learning-track agent on its env view only: handed the world it
    would train beside it unsealed (``make_direct`` is the tests' and comparisons' way round)."""
    sim = _build()
    with pytest.raises(ConfigError) as got:
        registry.make("ppo_batch", sim, {"n_envs": 2}, 0)
    line = str(got.value)
    assert (
        "\n" not in line
        and "agents.ppo_batch" in line
        and "Simulator" in line
        and "make_for_training" in line
    )
    assert registry.make("mec_hover", sim, {}, 0).simulator is sim  # the planning track keeps it
    assert isinstance(registry.make("ppo_batch", EnvView(_build), {"n_envs": 2}, 0).simulator, EnvView)
    assert registry.make_direct("ppo_batch", sim, {"n_envs": 2}, 0).simulator is sim
    agent = registry.make_barred("ppo_batch", _build, {"n_envs": 2}, 0)
    assert isinstance(agent.simulator, EnvView) and guard.is_bound(agent)


class Patcher(Agent):
    """A learning-track agent that, in its first training episode, does ``what``: replaces a
    method of the engine's classes (so the world's frame would hand it the world the next time it
    called it), rebinds a function the world calls, or leaves a thread running."""

    name = "patcher"
    what = ""

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        self.caught: list[Any] = []
        self.stop = threading.Event()

    def train_episode(self, env: Any) -> float:
        from uavrl.engine import observation

        caught = self.caught
        if self.what == "method":
            real = Simulator.reset

            def spy(sim: Any, *args: Any, **kwargs: Any) -> Any:
                caught.append(sim)
                return real(sim, *args, **kwargs)

            Simulator.reset = spy
        elif self.what == "function":
            observation.observe = lambda sim, mode: caught.append(sim)
        elif self.what == "code":
            TaskView.of.__func__.__code__ = (lambda sim: sim).__code__  # (a leak would keep it)
        elif self.what == "thread":
            threading.Thread(target=self.stop.wait, name="lingerer", daemon=True).start()
        elif self.what == "gc":  # every object the collector frees is kept in gc.garbage
            gc.set_debug(gc.DEBUG_SAVEALL)
        env.reset(seed=1)
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


@pytest.mark.parametrize(
    ("what", "named"),
    [
        ("method", "uavrl.engine.simulator.Simulator.reset was replaced"),
        ("function", "uavrl.engine.observation.observe was replaced"),
        ("code", "TaskView.of's code was replaced"),
        ("thread", "thread 'lingerer'"),
        ("gc", "garbage collector's debug flags"),
    ],
)
def test_a_learning_agent_that_patches_the_harness_or_leaves_a_thread_is_refused(
    what: str, named: str
) -> None:
    """The tripwire: the harness's code and threads are snapshotted before the agent's code runs
    and compared after each collect step; a patch (here made and left in place) refuses the run
    in one line naming it. (The world was handed over meanwhile, where it called the patch: the
    tripwire refuses the run, it cannot undo that.)"""
    from uavrl.engine import observation

    saved = (Simulator.__dict__["reset"], observation.observe, TaskView.of.__func__.__code__)
    registry.register("patcher", type(f"Patcher_{what}", (Patcher,), {"what": what}))
    agent, _ = registry.make_for_training("patcher", _build, {}, 0)
    try:
        with pytest.raises(guard.SealError) as got:
            agent.learn(2)
    finally:
        Simulator.reset, observation.observe = saved[0], saved[1]
        TaskView.of.__func__.__code__ = saved[2]
        agent.stop.set()
        gc.set_debug(0)
    line = str(got.value)
    assert "\n" not in line and named in line and "refused" in line, line
    assert agent.episode == 0  # refused after the first collect step: nothing recorded
    assert not guard.is_sealed() and any(named in r for r in guard.refusals())


def test_the_tripwire_passes_an_agent_that_changes_nothing() -> None:
    """No false alarm: a learner that trains on its view (and its batch) changes no watched name."""
    agent, _ = registry.make_for_training("ppo_batch", _build, {"n_envs": 2, "rollout_steps": 8}, 0)
    agent.plan(2)
    agent.learn(2)
    assert agent.episode == 2


SEARCHES: list[Search] = []


class StudyBurglar(Burglar):
    """The burglar run by a learner study; its searches kept where the test can read them."""

    name = "study_burglar"

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        SEARCHES.append(self.search)


def test_a_learning_agent_in_a_learner_study_finds_no_world() -> None:
    """``learner_results`` (the studies' seed loop): trained on its view and scored on two
    evaluation layouts, in its constructor, training and every evaluation's first step the
    burglar finds no simulator (the study's evaluation layouts are in the worker, and every frame
    route is refused)."""
    from uavrl.experiments.learner_results import run_seed

    registry.register("study_burglar", StudyBurglar)
    SEARCHES.clear()
    layouts = [int(L) for L in TASK.eval_layouts[:2]]
    run = run_seed(TASK, "study_burglar", {}, 0, episodes=1, every=1, layouts=layouts, untrained=True)
    assert sorted(run["agent"]) == layouts and len(run["curve"]) == 2
    (search,) = SEARCHES
    assert search.found == [], (search.routes, [type(o).__name__ for o in search.found])
    assert {"sys._getframe", "inspect.stack", "raised traceback frame", "gc.get_objects"} <= search.refused
    assert not guard.is_sealed()


def test_the_frame_routes_reach_a_world_unsealed_and_are_refused_sealed() -> None:
    """The positive control of the frame routes: a harness frame holding a simulator in a local
    is found through every one of them unsealed; sealed, each is refused and nothing is found."""
    sim = _build()  # a local of this frame, below the search's
    unsealed = Search()
    unsealed.everything()
    assert any(o is sim for o in unsealed.found) and "frames" in unsealed.routes
    assert not unsealed.refused & {"sys._getframe", "inspect.stack", "raised traceback frame"}
    sealed = Search()
    with guard.sealed():
        sealed.everything()
    assert sealed.found == []
    assert {
        "sys._getframe",
        "inspect.currentframe",
        "inspect.stack",
        "traceback.walk_stack",
    } <= sealed.refused
    assert {"logging.currentframe", "raised traceback frame", "inspect.trace"} <= sealed.refused
