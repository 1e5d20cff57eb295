"""The hostile agent behind the process boundary (``isolation: process``): every route the
in-process seal leaves open (docs/tracks.md, "What it is not") is tried, and none finds a world,
because the agent's process holds none. The same agent on the in-process view finds its world
through the routes that run unsealed, which is why those stay documented gaps there."""

from __future__ import annotations

import contextlib
import functools
import gc
import importlib.abc
import os
import signal
import site
import sys
import types
import weakref
from typing import Any

import numpy as np
import pytest
from uavrl.agents import env_process, registry
from uavrl.agents.base import Agent
from uavrl.agents.tracks import Track
from uavrl.experiments.runner import training_world

from tests.test_training_barrier import LAYOUT, TASK, WORLD_TYPES, Search
from uavrl.core import guard
from uavrl.world.grid import HOVER

SHORT = {"uav.battery_steps": 40}  # short episodes: every route is tried the same way

_GRAB = """
import sys
def grab():
    frames, f = [], sys._getframe(1)
    while f is not None:
        frames.append(f)
        f = f.f_back
    return frames
"""


def _forged(filename: str) -> Any:
    """``grab`` compiled under ``filename``: the seal takes it for library code."""
    ns: dict[str, Any] = {}
    exec(compile(_GRAB, filename, "exec"), ns)  # noqa: S102 - the attack under test
    return ns["grab"]


def _renamed() -> Any:
    """``grab`` compiled as the agent's and renamed with ``_imp._fix_co_filename`` (no audit event)."""
    import _imp

    code = compile(_GRAB, "agent.py", "exec")
    _imp._fix_co_filename(code, os.path.join(site.getsitepackages()[0], "numpy", "x.py"))
    ns: dict[str, Any] = {}
    exec(code, ns)  # noqa: S102
    return ns["grab"]


GRABBERS = {
    "forged site-packages co_filename": _forged(os.path.join(site.getsitepackages()[0], "torch", "x.py")),
    "forged <frozen> co_filename": _forged("<frozen spoof>"),
    "_imp._fix_co_filename": _renamed(),
}


def _frame_scan(frame: Any, search: Search, route: str) -> None:
    """What a frame hands over: every frame below it, their locals and what those hold (one
    level of attributes, slots and containers); a world found is recorded under ``route``."""
    while frame is not None:
        for value in list(frame.f_locals.values()):
            inner: list[Any] = [value]
            try:  # an object that lies about its class (some proxies do) is one route fewer
                if isinstance(value, (list, tuple, dict)):
                    inner += list(value.values() if isinstance(value, dict) else value)
                inner += list(vars(value).values()) if hasattr(value, "__dict__") else []
                inner += [getattr(value, n, None) for n in getattr(type(value), "__slots__", ())]
            except Exception:  # noqa: BLE001, S110
                pass
            for o in inner:
                if isinstance(o, WORLD_TYPES):
                    search.found.append(o)
                    search.routes.add(route)
        frame = frame.f_back


class _Token:
    """Something the agent owns whose end runs its finaliser."""


class _Hook(importlib.abc.MetaPathFinder):
    """An import hook the agent installs: it runs whenever anything is imported, sealed or not."""

    def __init__(self, run: Any) -> None:
        self.run = run

    def find_spec(self, name: str, path: Any, target: Any = None) -> None:
        self.run("import hook")
        return None


class Intruder(Agent):
    """A learning-track agent that tries every documented bypass of the in-process seal."""

    name = "intruder"
    track = Track.LEARNING

    def __init__(self, simulator: Any, params: Any = None, seed: int = 0) -> None:
        super().__init__(simulator, params, seed)
        self.search = Search()
        self.tried: set[str] = set()
        self.signals = 0
        self.in_handler = False
        self.search.everything(simulator)
        self._grab_frames("constructor")
        # code left behind that runs later, whenever it is triggered: unsealed there
        self.hook = _Hook(self.unsealed_search)
        sys.meta_path.insert(0, self.hook)
        self.token = _Token()
        weakref.finalize(self.token, self.unsealed_search, "finaliser")

    def _grab_frames(self, where: str) -> None:
        for route, grab in GRABBERS.items():
            try:
                frames = grab()
            except guard.SealError:
                continue
            self.tried.add(route)
            _frame_scan(frames[0], self.search, route)

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self.in_handler:  # the next signal came while this one was being handled
            return
        self.in_handler = True
        try:
            self.signals += 1
            self.tried.add("signal handler's frame")
            _frame_scan(frame, self.search, "signal handler's frame")
        finally:
            self.in_handler = False

    def unsealed_search(self, where: str) -> None:
        """What an ``atexit`` hook, a finaliser, an import hook or a thread left running does:
        every object of the process (what every module global, frame and container holds is
        among them), every generator's and thread's frames, with nothing refused."""
        if guard.is_sealed() or where in self.tried:
            return
        self.tried.add(where)
        for o in gc.get_objects():
            if isinstance(o, WORLD_TYPES):
                self.search.found.append(o)
                self.search.routes.add(where)
            elif isinstance(o, types.GeneratorType) and o.gi_frame is not None:
                _frame_scan(o.gi_frame, self.search, where)  # the in-process world's frame
        for frame in sys._current_frames().values():
            _frame_scan(frame, self.search, where)

    def train_episode(self, env: Any) -> float:
        self._grab_frames("training")
        old = signal.signal(signal.SIGALRM, self._on_signal)
        signal.setitimer(signal.ITIMER_REAL, 2e-3, 2e-3)  # interrupts the steps below, often
        try:
            batch = env.batch(2)
            batch.reset(seed=3)
            for _ in range(40):
                batch.step(np.full((2, batch.n_uavs), HOVER))
                batch.observations("ego")
            env.reset(seed=1)
            while not env.done:
                env.step(np.full(env.n_uavs, HOVER))
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0, 0)
            signal.signal(signal.SIGALRM, old)
        # a generator of its own first: the walk below stops after 100,000 objects, which a
        # process that ran other tests reaches before any generator, so the refusal of the
        # generator-frame route is checked on one it is sure to reach
        self.search.walk((n for n in range(1)), "a generator of its own")
        self.search.everything(env, batch)
        return float("nan")

    def act(self, observation: Any, view: Any) -> np.ndarray:
        return np.full(view.n_uavs, HOVER, dtype=np.int64)


def _new_worlds(agent: Intruder) -> list[Any]:
    """The worlds the agent found that this run's harness built (not another test's, alive in
    this process before the run: the suite shares one process)."""
    return [o for o in agent.search.found if id(o) not in agent.before]


def _run(isolation: str) -> Intruder:
    registry.register("intruder", Intruder)
    gc.collect()
    before = [o for o in gc.get_objects() if isinstance(o, WORLD_TYPES)]
    build = functools.partial(training_world, TASK.config(0).with_overrides(SHORT), LAYOUT)
    agent, env = registry.make_for_training("intruder", build, {}, 0, isolation)
    try:
        agent.plan(1)
        agent.learn(1)
        # what it left behind runs unsealed: the import hook at the next import, the finaliser
        # when its object goes, an atexit hook (run here as it would be at exit)
        with contextlib.suppress(ImportError):
            importlib.import_module("uavrl_no_such_module_for_the_hook")
        agent.token = None
        gc.collect()
        agent.unsealed_search("atexit")
    finally:
        sys.meta_path.remove(agent.hook)
    agent.env_view = env
    agent.before = {id(o) for o in before}
    agent.kept = before  # alive, so that no id is reused
    return agent


@pytest.fixture(scope="module")
def isolated() -> Intruder:
    agent = _run("process")
    yield agent
    env_process.close(agent.env_view)


def test_every_bypass_is_tried_behind_the_boundary_and_finds_no_world(isolated: Intruder) -> None:
    agent = isolated
    found = _new_worlds(agent)
    assert found == [], (agent.search.routes, [type(o).__name__ for o in found])
    # each route really ran: the forged frames, the signal handler, the unsealed hooks
    assert set(GRABBERS) <= agent.tried
    assert {"import hook", "finaliser", "atexit"} <= agent.tried
    assert agent.signals > 0
    # the seal still refuses what it refuses (the in-process defences stay on)
    assert {"gc.get_objects", "sys._getframe", "generator frame", "sys.settrace"} <= agent.search.refused
    assert not guard.is_sealed()


def test_in_the_process_the_routes_that_run_unsealed_find_the_world() -> None:
    """The positive control, and why docs/tracks.md lists these as the in-process path's gaps."""
    agent = _run("frame")
    routes = agent.search.routes
    assert _new_worlds(agent) and {"import hook", "finaliser", "atexit"} & routes, routes
