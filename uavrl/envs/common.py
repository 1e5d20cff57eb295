"""The one construction path of every face: a config or a task -> a simulator or a batch -> spaces.

Every face (gymnasium, its vector form, the one-UAV env, PettingZoo, SB3's VecEnv, TorchRL) is
built from here, so what a keyword means, which batch a face steps and what its observation box
is are decided once:

- :func:`build_simulator`: one simulator from a preset (or config) with overrides, or from a
  saved scenario file; :func:`build_batch`: B deployments of a config (copies of one layout, or
  one per UE seed); :func:`task_batch`: B copies of a registered task's simulator;
- :func:`face_batch`: the batch a batched face steps, checked for what the face needs;
- :func:`observation_box`: the observation space of one UAV, or of N of them;
- :class:`SimulatorFace`: the part of a one-simulator face that is the same for all of them (the
  simulator, the observation and render modes, ``render()``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config, resolve
from uavrl.core.errors import ConfigError
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import FEATURES, check_mode, observation_bounds
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import make_simulator
from uavrl.world.scenario import load_scenario, make_scenario

RENDER_MODES = (None, "rgb_array")


def check_render_mode(render_mode: str | None) -> str | None:
    """Validate a render mode (every face renders the same map)."""
    if render_mode not in RENDER_MODES:
        raise ConfigError("render_mode", render_mode, "None or 'rgb_array'")
    return render_mode


def build_simulator(
    preset: str = "paper",
    config: Config | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    scenario_seed: int = 0,
    scenario_path: str | Path | None = None,
    backend: str = "fast",
    record_trajectory: bool = True,
    **leaf_overrides: Any,
) -> Simulator:
    """A simulator for a preset (or config) with overrides, or for a saved scenario file.

    ``overrides`` takes dotted names (``{"channel.rate_threshold_bps": 500}``); other keyword
    arguments name a config field by its leaf name (``rate_threshold_bps=500``).
    """
    if scenario_path is not None:
        scenario = load_scenario(scenario_path)
        if overrides or leaf_overrides:
            cfg = scenario.config.with_overrides(overrides or {}, **leaf_overrides)
            scenario = type(scenario)(
                config=cfg,
                seed=scenario.seed,
                tbs_xy_m=scenario.tbs_xy_m,
                tbs_working=scenario.tbs_working,
                users_xy_m=scenario.users_xy_m,
                user_home_tbs=scenario.user_home_tbs,
            )
    else:
        cfg = resolve(preset, overrides, config).with_overrides(**leaf_overrides)
        scenario = make_scenario(cfg, scenario_seed)
    return Simulator(scenario=scenario, backend=backend, record_trajectory=record_trajectory)


def build_batch(
    num_envs: int = 8,
    preset: str = "paper",
    config: Config | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    scenario_seed: int = 0,
    scenario_seeds: Sequence[int] | None = None,
    backend: str = "fast",
    final_modes: Sequence[str] = ("position",),
    **leaf_overrides: Any,
) -> BatchedSimulator:
    """B deployments of a preset (or config) with overrides, stepped together.

    ``num_envs`` copies of the deployment of ``scenario_seed`` (each in its own world), or, with
    ``scenario_seeds``, one deployment per UE seed (padded to the largest N; ``num_envs`` is then
    ignored). ``final_modes``: the observation modes the batch keeps at an episode's end.
    """
    cfg = resolve(preset, overrides, config).with_overrides(**leaf_overrides)
    kw: dict[str, Any] = {"backend": backend, "final_modes": tuple(final_modes)}
    if scenario_seeds is not None:
        return BatchedSimulator.layouts(list(scenario_seeds), cfg, **kw)
    return BatchedSimulator.copies(num_envs, cfg, scenario_seed, **kw)


def task_batch(
    num_envs: int,
    task: str = "paper",
    layout: int | None = None,
    seed: int = 0,
    split: str = "train",
    backend: str = "fast",
    final_modes: Sequence[str] = ("position",),
) -> BatchedSimulator:
    """``num_envs`` copies of a registered task's simulator: copies of its layout, each in its own
    world, or, for a ``per-episode`` task, copies that each draw a new layout from the pool at
    every reset."""
    sim = make_simulator(task, layout, seed, split, backend=backend)
    return BatchedSimulator.for_training(
        sim, num_envs, layout_per_episode=True, final_modes=tuple(final_modes)
    )


def face_batch(
    simulator: Simulator | BatchedSimulator, observation: str, auto_reset: bool = False, **of_kwargs: Any
) -> BatchedSimulator:
    """The batch a batched face steps: ``simulator`` itself when it is one (checked to keep the
    final ``observation``s and, with ``auto_reset``, to restart its copies), else its batch of one
    (built with ``of_kwargs``, its final ``observation``s kept)."""
    mode = check_mode(observation)
    if isinstance(simulator, BatchedSimulator) or getattr(simulator, "is_batch_view", False):
        batch = simulator  # a batch, or the env view of one (uavrl.agents.env_view.BatchEnvView)
    else:
        finals = tuple(dict.fromkeys(("position", mode)))
        batch = BatchedSimulator.of(simulator, final_modes=finals, **of_kwargs)
    if auto_reset and not batch.auto_reset:
        raise ValueError("this face needs a batch built with auto_reset=True")
    if mode not in batch.final_modes:
        raise ValueError(f"the batch keeps no final {mode!r} observations (final_modes)")
    return batch


def observation_box(mode: str, n_uavs: int | None = None) -> gym.spaces.Box:
    """The float32 observation space of one UAV, ``(F,)``, or with ``n_uavs`` of N UAVs, ``(N, F)``."""
    low, high = observation_bounds(mode)
    shape = (FEATURES[mode],) if n_uavs is None else (int(n_uavs), FEATURES[mode])
    return gym.spaces.Box(low=low, high=high, shape=shape, dtype=np.float32)


class SimulatorFace:
    """The part of every one-simulator face that is the same.

    ``SimulatorFace(preset, observation=..., render_mode=..., simulator=..., **simulator_kwargs)``
    sets the simulator and the modes (:meth:`open_face`), then calls the face's own
    :meth:`make_spaces`; a face with arguments of its own calls :meth:`open_face` itself.

    Attributes:
        sim: the simulator the face steps.
        observation_mode: ``"position"``, ``"rich"``, ``"local"`` or ``"ego"``
            (see :mod:`uavrl.engine.observation`).
        render_mode: ``None`` or ``"rgb_array"``.
    """

    sim: Simulator
    observation_mode: str
    render_mode: str | None

    def __init__(
        self,
        preset: str = "paper",
        *,
        observation: str = "position",
        render_mode: str | None = None,
        simulator: Simulator | None = None,
        **simulator_kwargs: Any,
    ) -> None:
        self.open_face(simulator, observation, render_mode, preset=preset, **simulator_kwargs)
        self.make_spaces()

    def open_face(
        self,
        simulator: Simulator | None = None,
        observation: str = "position",
        render_mode: str | None = None,
        **simulator_kwargs: Any,
    ) -> None:
        """Set the simulator (``simulator``, else :func:`build_simulator` of ``simulator_kwargs``:
        preset, config, overrides, scenario_seed, scenario_path, backend and leaf overrides) and
        the checked modes."""
        self.sim = simulator or build_simulator(**simulator_kwargs)
        self.observation_mode = check_mode(observation)
        self.render_mode = check_render_mode(render_mode)

    def make_spaces(self) -> None:
        """Set the face's spaces from ``sim`` and ``observation_mode`` (each face writes it)."""
        raise NotImplementedError(f"{type(self).__name__} writes make_spaces()")

    @property
    def n_uavs(self) -> int:
        """N, the simulator's number of UAVs."""
        return self.sim.n_uavs

    def render(self) -> NDArray[np.uint8] | None:
        """The map as an RGB array (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from uavrl.viz.render import render_rgb  # matplotlib: only when a face renders

        return render_rgb(self.sim)
