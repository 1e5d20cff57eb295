"""Agents by name: the built-in ones, the named configurations shipped as parameter files
(``agents/configs/<name>.yaml`` with a ``variant:`` block, :mod:`uavrl.agents.variants`), and any a
package adds through the ``uavrl.agents`` entry-point group (``[project.entry-points."uavrl.agents"]
my_agent = "my_pkg:MyAgent"``), so a new agent needs no change to the harness. See
``docs/extending.md``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from uavrl.agents import variants
from uavrl.agents.env_process import make_view
from uavrl.agents.env_view import EnvView
from uavrl.agents.tracks import declares_track, is_planning, reads_the_simulator, reads_the_simulator_error

from uavrl.core import guard, tamper
from uavrl.core.errors import ConfigError, did_you_mean
from uavrl.core.guard import sealed

ENTRY_POINT_GROUP = "uavrl.agents"

_BUILTIN = {
    "tabular": "uavrl.agents.tabular:TabularQAgent",
    "dqn": "uavrl.agents.sb3_agents:DQNAgent",
    "ppo": "uavrl.agents.sb3_agents:PPOAgent",
    "mec_hover": "uavrl.agents.baselines:MECHoverAgent",
    "random_walk": "uavrl.agents.baselines:RandomWalkAgent",
    "greedy": "uavrl.agents.baselines:GreedyAgent",
    "mappo": "uavrl.agents.mappo:MAPPOAgent",
    "ppo_batch": "uavrl.agents.ppo_batch:PPOBatchAgent",
    "dqn_batch": "uavrl.agents.dqn_batch:DQNBatchAgent",
    "vdn": "uavrl.agents.vdn:VDNAgent",
    "ppo_from_centres": "uavrl.agents.centre_start:PPOFromCentresAgent",
    "dqn_from_centres": "uavrl.agents.centre_start:DQNFromCentresAgent",
    "tabular_coarse": "uavrl.agents.coarse_tabular:CoarseTabularAgent",
    "cem_placement": "uavrl.agents.cem_placement:CEMPlacementAgent",
}
_registered: dict[str, Callable[..., Any] | str] = {}


def register(name: str, factory: Callable[..., Any] | str) -> None:
    """Add an agent: ``factory(simulator, params, seed)`` or a ``"module:attr"`` string."""
    _registered[name] = factory


def _entry_points() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Every agent name: built in, shipped configurations, registered at run time, from entry points."""
    return sorted({*_BUILTIN, *variants.shipped(), *_entry_points(), *_registered})


def _resolve(target: Callable[..., Any] | str) -> Callable[..., Any]:
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def get(name: str) -> Callable[..., Any]:
    """The factory of agent ``name``; an unknown name is a ConfigError with a did-you-mean.

    A shipped configuration's factory is a :class:`~uavrl.agents.variants.Configured` over its
    agent's factory (which may itself be a configuration).
    """
    return _get(name, ())


def _get(name: str, seen: tuple[str, ...]) -> Callable[..., Any]:
    if name in _registered:
        return _resolve(_registered[name])
    if name in _BUILTIN:
        return _resolve(_BUILTIN[name])
    shipped = variants.shipped()
    if name in shipped:
        variant = shipped[name]
        if variant.agent in (*seen, name):
            raise ConfigError(
                f"variant.agent of {variant.source.name}", variant.agent, "an agent other than itself"
            )
        return variants.Configured(variant, _get(variant.agent, (*seen, name)))
    eps = _entry_points()
    if name in eps:
        return _resolve(eps[name])
    names = available()
    raise ConfigError("agent", name, "one of: " + ", ".join(names) + did_you_mean(name, names))


def make(name: str, simulator: Any, params: dict[str, Any] | None = None, seed: int = 0) -> Any:
    """Build agent ``name`` on ``simulator``: a planning-track agent on the simulator, a
    learning-track agent only on an :class:`~uavrl.agents.env_view.EnvView` (handed a world
    directly it would train beside it, unsealed: refused in one line naming the agent; build it
    with :func:`make_for_training`, or with :func:`make_direct` where nothing it scores is cited)."""
    factory = get(name)
    if not is_planning(factory) and not isinstance(simulator, EnvView):
        raise ConfigError(
            f"agents.{name}",
            f"a learning-track agent handed a {type(simulator).__name__}",
            "its env view: registry.make_for_training(name, build, ...) (docs/tracks.md)",
        )
    return factory(simulator, params or {}, seed)


def make_direct(name: str, simulator: Any, params: dict[str, Any] | None = None, seed: int = 0) -> Any:
    """Build agent ``name`` on ``simulator`` whatever its track, outside the barrier: a
    learning-track agent then holds the world and trains unsealed. For the tests and the
    comparisons that measure the barrier itself (the same agent on its simulator and on its view),
    never for a number that is ranked or cited."""
    return get(name)(simulator, params or {}, seed)


def make_barred(
    name: str,
    world: Callable[[], Any],
    params: dict[str, Any] | None = None,
    seed: int = 0,
    isolation: str = "frame",
) -> Any:
    """Agent ``name`` built by its track on the training world ``world()`` makes
    (:func:`make_for_training`, without what it was handed): the studies' and benches' way."""
    return make_for_training(name, world, params, seed, isolation)[0]


def make_for_training(
    name: str,
    build: Callable[[], Any],
    params: dict[str, Any] | None = None,
    seed: int = 0,
    isolation: str = "frame",
) -> tuple[Any, Any]:
    """Build agent ``name`` on the training world ``build()`` makes, by its track; (agent, what it
    was handed).

    A planning-track agent is handed the simulator. A learning-track agent is handed an
    :class:`~uavrl.agents.env_view.EnvView` whose world ``build`` makes inside the view (the
    caller keeps no reference to it), and its constructor runs sealed
    (:func:`uavrl.core.guard.sealed`). A learning-track agent whose constructor asks the view for
    what only a simulator has (an agent that needs the model but declares no track) is refused in
    one line naming it, its track and what to declare. The harness's code is snapshotted before
    the constructor runs (:func:`uavrl.core.tamper.arm`) and checked after it and after each of
    the agent's calls (:func:`uavrl.core.guard.check`): a patch of it refuses the run.

    ``isolation`` (the harness's choice, :data:`uavrl.agents.env_process.ISOLATIONS`): where a
    learning-track agent's world lives, ``frame`` (in this process, in the view's generator frame)
    or ``process`` (in a child process, :mod:`uavrl.agents.env_process`: ``build`` must pickle);
    the same episodes either way. A planning-track agent is handed its simulator whatever it says.
    """
    factory = get(name)
    if is_planning(factory):
        sim = build()
        return factory(sim, params or {}, seed), sim
    env = make_view(build, isolation)
    wire = tamper.arm()  # the harness's code and threads before the agent's code first runs
    try:
        with sealed():
            agent = factory(env, params or {}, seed)
    except AttributeError as exc:  # an agent that needs the simulator, on the learning track
        if not reads_the_simulator(exc):
            raise
        from uavrl.agents.base import Agent

        raise reads_the_simulator_error(name, declares_track(factory, Agent), exc.name) from None
    guard.bind(agent, wire)  # learn, act, save, checkpoint, restore and plan run sealed from now on
    guard.check(agent, f"agent {name!r}'s construction")
    from uavrl.agents.base import check_learns_sealed  # base imports nothing of the registry

    check_learns_sealed(agent)
    if is_planning(agent):  # a learning-track factory that built a planning-track agent
        raise ConfigError(f"agents.{name}.track", "planning", "the track its factory declares (learning)")
    return agent, env
