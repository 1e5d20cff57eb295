"""The two tracks an agent is ranked on, declared by the agent's class and read by the harness.

- ``learning``: the agent sees what the environment API gives and nothing else: observations,
  rewards, the task's published description (:class:`uavrl.agents.view.TaskView`: each UAV's
  area, the grid, the action space, the horizon). In training it is handed the env API of its
  training world (:mod:`uavrl.agents.env_view`), the world out of its reach, its code sealed
  (:mod:`uavrl.core.guard`). In evaluation its process never holds a simulator of the evaluation
  layouts: the harness runs them in a worker process (:mod:`uavrl.experiments.eval_worker`) and
  hands the agent observations only.
- ``planning``: the agent uses the model (the simulator: UE positions, served counts, look-ahead,
  a planned placement). It is handed the simulator and ranked separately.

The track is a typed class-level capability (``track: ClassVar[Track]``), in the manner of
BenchMARL's declared algorithm capabilities: the harness reads :func:`track_of`, it does not probe
an agent's attributes. An agent that declares nothing is on the learning track, so a new agent is
barred from the model unless it says otherwise.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

from uavrl.agents.env_view import BatchEnvView, EnvView

from uavrl.core.errors import ConfigError


class Track(str, Enum):
    """The track an agent is ranked on."""

    LEARNING = "learning"
    PLANNING = "planning"


def track_of(agent: Any) -> Track:
    """The declared track of an agent class, instance or factory (a named configuration's factory
    answers with its agent's); a ConfigError naming the agent when malformed. An agent instance
    answers with its class's declaration: what it sets on itself does not move it."""
    owner = agent if isinstance(agent, type) or not hasattr(type(agent), "act") else type(agent)
    track = getattr(owner, "track", Track.LEARNING)
    if not isinstance(track, Track):
        name = getattr(agent, "name", getattr(agent, "__name__", type(agent).__name__))
        raise ConfigError(f"agents.{name}.track", track, "Track.LEARNING or Track.PLANNING")
    return track


def is_planning(agent: Any) -> bool:
    """Whether ``agent`` (a class or an instance) declares the planning track."""
    return track_of(agent) is Track.PLANNING


def declares_track(factory: Any, default: type) -> bool:
    """Whether ``factory`` (an agent class, a named configuration's factory, or any callable)
    declares its track itself, rather than falling back to the learning track that ``default``
    (the agents' base class) declares for every agent."""
    base = getattr(factory, "base", None)
    if base is not None and not isinstance(factory, type):  # a named configuration: its agent's
        return declares_track(base, default)
    if isinstance(factory, type):
        return any("track" in vars(c) for c in factory.__mro__ if c not in (default, object))
    return "track" in getattr(factory, "__dict__", {})


def reads_the_simulator_error(name: str, declared: bool, attribute: str | None) -> ConfigError:
    """The one line refusing agent ``name`` on the learning track when its code asked the env view
    it is handed for ``attribute``, which only a simulator has: it names the agent, its track
    (declared, or the default where it declares none) and what to declare."""
    track = "learning" if declared else "none declared (so learning)"
    return ConfigError(
        f"agents.{name}.track",
        track,
        f"track = Track.PLANNING declared on the agent's class: it reads the simulator's "
        f"{attribute!r}, which the learning track's env view does not have (docs/tracks.md)",
    )


def reads_the_simulator(exc: AttributeError) -> bool:
    """Whether ``exc`` is an agent asking the env view it was handed (or a batch view of it) for
    an attribute it lacks: an agent that needs the simulator."""
    return isinstance(getattr(exc, "obj", None), (EnvView, BatchEnvView))
