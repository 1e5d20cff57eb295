"""Pictures of a changing world over time: walking users, failed TBSs, the UAVs' moves.

:func:`record_frames` steps a simulator under a policy and keeps a :class:`Frame` every
``every`` steps (the deployment of that moment, so moved UEs, failed TBSs and grown areas show,
and who is served); :func:`write_gif` writes them as an animated GIF (matplotlib's animation
writer ``pillow``), :func:`write_strip` as one PNG of side-by-side panels. Both write atomically.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from numpy.typing import NDArray

from uavrl.core.io import atomic_path
from uavrl.viz.render import draw_map
from uavrl.world.deployment import Deployment
from uavrl.world.energy import step_duration_s

if TYPE_CHECKING:
    from uavrl.engine.simulator import Simulator


@dataclass(frozen=True)
class Frame:
    """The world at one moment.

    Attributes:
        step: steps taken.
        time_s: simulated time (s).
        deployment: the deployment then (UE positions, TBS states, targets, areas).
        uav_xyz_m: (N, 3) UAV positions (m).
        trail_m: (K, N, 3) the UAVs' positions over the steps before (m).
        served: (M,) which UEs were served.
        coverage: fraction of the targets served.
    """

    step: int
    time_s: float
    deployment: Deployment
    uav_xyz_m: NDArray[np.float64]
    trail_m: NDArray[np.float64]
    served: NDArray[np.bool_]
    coverage: float


def snapshot(sim: Simulator, trail_m: NDArray[np.float64], time_s: float) -> Frame:
    """A :class:`Frame` of the simulator's current state (``trail_m``: the UAVs' path so far, m;
    ``time_s``: the episode's clock, s)."""
    state = sim.network_state()
    return Frame(
        step=sim.stats.steps,
        time_s=time_s,
        deployment=sim.deployment,
        uav_xyz_m=sim.positions_m(),
        trail_m=trail_m,
        served=state.served.copy(),
        coverage=sim.stats.coverage,
    )


def record_frames(
    sim: Simulator,
    policy: Callable[[object], NDArray[np.int64]],
    seed: int,
    every: int = 25,
    max_steps: int | None = None,
    on_reset: Callable[[object], None] | None = None,
) -> list[Frame]:
    """One episode from ``reset(seed)`` under ``policy(sim) -> actions``; a frame every ``every`` steps.

    ``on_reset(sim)`` runs right after the reset (an agent's ``reset_episode``).
    """
    sim.reset(seed=seed)
    if on_reset is not None:
        on_reset(sim)
    step_s = step_duration_s(sim.config)
    trail = [sim.positions_m()]
    frames = [snapshot(sim, np.array(trail), 0.0)]
    steps = 0
    while not sim.done and (max_steps is None or steps < max_steps):
        sim.step(np.asarray(policy(sim), dtype=np.int64))
        steps += 1
        trail.append(sim.positions_m())
        if steps % every == 0 or sim.done:
            frames.append(snapshot(sim, np.array(trail), steps * step_s))
    return frames


def _title(frame: Frame) -> str:
    down = int((~frame.deployment.scenario.tbs_working).sum())
    return f"t = {frame.time_s:.0f} s (step {frame.step}), coverage {frame.coverage:.0%}, {down} TBS down"


def _draw(ax: plt.Axes, frame: Frame, legend: bool = False) -> None:
    draw_map(
        ax,
        frame.deployment,
        frame.uav_xyz_m,
        frame.trail_m,
        frame.served,
        title=_title(frame),
        sweep=False,
        legend=legend,
    )


def write_gif(frames: Sequence[Frame], path: str | Path, fps: float = 4.0, size_in: float = 6.0) -> None:
    """An animated GIF of ``frames`` (matplotlib's ``pillow`` writer)."""
    fig, ax = plt.subplots(figsize=(size_in, size_in), dpi=90)
    try:

        def update(k: int) -> list:
            ax.clear()
            _draw(ax, frames[k])
            return []

        anim = FuncAnimation(fig, update, frames=len(frames), blit=False)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # the writer picks the format from the suffix, so the temporary file ends in .gif
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".gif", dir=path.parent)
        os.close(fd)
        try:
            anim.save(tmp, writer=PillowWriter(fps=fps))
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    finally:
        plt.close(fig)


def write_strip(frames: Sequence[Frame], path: str | Path, panels: int = 4, size_in: float = 4.0) -> None:
    """One PNG of ``panels`` frames side by side, evenly spread over the episode."""
    pick = np.unique(np.linspace(0, len(frames) - 1, min(panels, len(frames))).round().astype(int))
    fig, axes = plt.subplots(1, len(pick), figsize=(size_in * len(pick), size_in), dpi=90, squeeze=False)
    try:
        for i, (ax, k) in enumerate(zip(axes[0], pick)):
            _draw(ax, frames[k], legend=i == len(pick) - 1)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def render_episode(
    agent,  # noqa: ANN001 - a uavrl.agents.base.Agent (the layer above)
    sim: Simulator,
    seed: int,
    png: str | Path,
    gif: str | Path,
    every: int = 25,
    fps: float = 4.0,
) -> list[Frame]:
    """One greedy episode of ``agent`` in ``sim``'s changing world: ``gif`` (every ``every``-th
    step) and ``png`` (a strip of four of those frames). Returns the frames."""
    frames = record_frames(
        sim, lambda s: agent.act(agent.observe(s), s), seed, every=every, on_reset=agent.reset_episode
    )
    write_gif(frames, gif, fps=fps)
    write_strip(frames, png)
    return frames
