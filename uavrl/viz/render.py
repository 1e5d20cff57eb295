"""Matplotlib maps of a scenario: TBSs, UEs, clusters, UAV areas, the sweep, positions and
trajectories; an episode as a PNG and as an animated GIF (matplotlib's pillow writer).

How to read a map (the legend, outside the axes, says the same):

- triangles are TBSs (filled: working, hollow: crashed); the solid maroon circle is a working
  TBS's coverage d_thrbs, the dashed grey one a crashed TBS's former coverage;
- black dots are UEs served by a working TBS; coloured dots are the UEs the zigzag sweep
  discovered (cs_m = 0), in the colour of their cluster; grey crosses are unserved UEs the sweep
  missed; the thin grey zigzag is the sweep's path;
- each coloured circle is a cluster's minimal enclosing circle (the UAV's area S_n), labelled
  ``C<k>`` at its centre (``+``) with k the row of the table ``uavrl scenario`` prints; a solid
  circle fits a UAV's reach, a dashed, thicker one is wider than the reach (no position of its
  UAV serves all its UEs: uncoverable);
- stars are UAVs (UAV k numbered, in its own colour), thick lines their trajectories; in an
  episode, filled coloured dots are served UEs and hollow ones unserved.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from numpy.typing import NDArray

from uavrl.core.io import atomic_path
from uavrl.engine.simulator import Simulator
from uavrl.world.deployment import Deployment

CLUSTER_CMAP = "tab10"
_PALETTE = [i for i in range(10) if i != 7]  # tab10 without its grey (grey means "crashed")
UNCOVERABLE_LS = (0, (5, 3))


def _new_figure(size_in: tuple[float, float], dpi: float) -> Figure:
    """A figure drawn by Agg, outside pyplot: no global backend switch, no figure registry."""
    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _figure_and_axes(size_in: tuple[float, float], dpi: float) -> tuple[Figure, Axes]:
    fig = _new_figure(size_in, dpi)
    return fig, fig.subplots()


def _colour(k: int) -> Any:
    return matplotlib.colormaps[CLUSTER_CMAP](_PALETTE[int(k) % len(_PALETTE)])


TRAJECTORY_LW = 2.2
"""Width of a UAV's trajectory (points): thick enough to follow at a GIF's resolution."""


def uav_colours(n: int) -> list[Any]:
    """One colour per UAV, UAV k in the colour of its trajectory (and of cluster k)."""
    return [_colour(k) for k in range(n)]


def draw_uavs(ax: Axes, positions_m: NDArray[np.float64]) -> tuple[Any, list[Any]]:
    """The UAVs at ``positions_m`` (N, 2 or 3; m) as stars, each in its own colour with a black edge,
    numbered: (stars, labels)."""
    n = len(positions_m)
    stars = ax.scatter(
        *positions_m[:, :2].T, s=180, c=uav_colours(n), edgecolors="black", lw=0.8, marker="*", zorder=8
    )
    labels = [
        ax.annotate(
            str(k),
            positions_m[k, :2],
            xytext=(-11, 5),
            textcoords="offset points",
            fontsize=7,
            fontweight="bold",
            zorder=9,
        )
        for k in range(n)
    ]
    return stars, labels


def map_extent_m(deployment: Deployment, margin_m: float = 150.0) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) in m: the world and every drawn circle (TBS coverage, clusters, UAV areas),
    ``margin_m`` (m) beyond."""
    sc = deployment.scenario
    w, h = sc.world_size_m
    xs, ys = [0.0, w], [0.0, h]
    r_tbs = sc.config.tbs.coverage_m
    for x, y in sc.tbs_xy_m:
        xs += [x - r_tbs, x + r_tbs]
        ys += [y - r_tbs, y + r_tbs]
    circles = [tuple(c) for c in deployment.circles] + [
        (x, y, r) for (x, y), r in zip(deployment.area_xy_m, deployment.area_radius_m)
    ]
    for x, y, r in circles:
        xs += [x - r, x + r]
        ys += [y - r, y + r]
    return min(xs) - margin_m, max(xs) + margin_m, min(ys) - margin_m, max(ys) + margin_m


def draw_map(
    ax: Axes,
    deployment: Deployment,
    uav_positions_m: NDArray[np.float64] | None = None,
    trajectories_m: NDArray[np.float64] | None = None,
    served: NDArray[np.bool_] | None = None,
    title: str | None = None,
    sweep: bool = True,
    legend: bool = True,
) -> None:
    """Draw the map on ``ax``.

    Args:
        uav_positions_m: (N, 3) UAV positions to mark.
        trajectories_m: (steps, N, 3) flown paths.
        served: (M,) one flag per UE: served targets are filled, the others hollow.
        sweep: draw the zigzag sweep's path.
        legend: put the legend outside the axes, on the right.
    """
    sc = deployment.scenario
    cfg = sc.config
    cs = sc.connection_state()
    handles: list[Any] = []

    # TBSs and their coverage
    for j, (x, y) in enumerate(sc.tbs_xy_m):
        ok = bool(sc.tbs_working[j])
        ax.add_patch(
            Circle(
                (x, y),
                cfg.tbs.coverage_m,
                fill=False,
                ls="-" if ok else "--",
                ec="maroon" if ok else "grey",
                lw=0.8,
            )
        )
        ax.scatter([x], [y], s=60, c="maroon" if ok else "white", edgecolors="maroon", marker="^", zorder=5)
        ax.annotate(
            f"TBS{j} {'working' if ok else 'crashed'}",
            (x, y),
            textcoords="offset points",
            xytext=(5, -10),
            fontsize=7,
        )
    handles += [
        Line2D([], [], ls="", marker="^", color="maroon", ms=7, label="working TBS"),
        Line2D([], [], ls="", marker="^", mfc="white", mec="maroon", ms=7, label="crashed TBS"),
        Line2D([], [], color="maroon", lw=0.8, label=f"working TBS coverage ({cfg.tbs.coverage_m:.0f} m)"),
        Line2D([], [], color="grey", lw=0.8, ls="--", label="crashed TBS's former coverage"),
    ]

    # the sweep
    if sweep and len(deployment.sweep.path_xy_m) > 1:
        ax.plot(*deployment.sweep.path_xy_m.T, c="grey", lw=0.6, alpha=0.6, zorder=1)
        handles.append(
            Line2D(
                [],
                [],
                color="grey",
                lw=0.6,
                label=f"zigzag sweep ({deployment.sweep.length_m / 1000:.1f} km at "
                f"{deployment.sweep.altitude_m:.0f} m)",
            )
        )

    # UEs
    ax.scatter(*sc.users_xy_m[cs == 1].T, s=4, c="black", zorder=2)
    handles.append(Line2D([], [], ls="", marker="o", color="black", ms=2.5, label="UE served by a TBS"))
    targets = deployment.target_users
    colours = np.array([_colour(g) for g in deployment.target_group]).reshape(-1, 4)
    if served is None:
        ax.scatter(*sc.users_xy_m[targets].T, s=9, c=colours, zorder=3)
        handles.append(
            Line2D(
                [],
                [],
                ls="",
                marker="o",
                color=_colour(0),
                ms=3.5,
                label="discovered UE (its cluster's colour)",
            )
        )
    else:
        ok = served[targets]
        ax.scatter(*sc.users_xy_m[targets[ok]].T, s=12, c=colours[ok], zorder=3)
        ax.scatter(
            *sc.users_xy_m[targets[~ok]].T, s=12, facecolors="none", edgecolors=colours[~ok], lw=0.8, zorder=3
        )
        handles += [
            Line2D([], [], ls="", marker="o", color=_colour(0), ms=3.5, label="UE served by a UAV"),
            Line2D(
                [], [], ls="", marker="o", mfc="none", mec=_colour(0), ms=3.5, label="discovered UE, unserved"
            ),
        ]
    undiscovered = np.flatnonzero((cs == 0) & ~deployment.sweep.discovered)
    if len(undiscovered):
        ax.scatter(*sc.users_xy_m[undiscovered].T, s=8, c="grey", marker="x", zorder=3)
        handles.append(
            Line2D([], [], ls="", marker="x", color="grey", ms=4, label="unserved UE the sweep missed")
        )

    # clusters (their enclosing circles are the UAV areas with the paper's clustering)
    oversized = set(deployment.oversized.tolist())
    for c, (x, y, r) in enumerate(deployment.circles):
        bad = c in oversized
        colour = _colour(c) if deployment.association == "cluster" else "dimgrey"
        ax.add_patch(
            Circle(
                (x, y),
                max(r, 1.0),
                fill=False,
                ec=colour,
                lw=1.8 if bad else 1.1,
                ls=UNCOVERABLE_LS if bad else "-",
                alpha=0.9,
                zorder=4,
            )
        )
        ax.scatter([x], [y], marker="+", s=40, c=[colour], lw=1.2, zorder=6)
        ax.annotate(
            f"C{c}" + (" (uncoverable)" if bad else ""),
            (x, y),
            textcoords="offset points",
            xytext=(4, 3),
            fontsize=7,
            color="black",
            zorder=7,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
        )
    reach = deployment.reach_m
    handles += [
        Line2D(
            [],
            [],
            color=_colour(0),
            lw=1.1,
            label=f"cluster's enclosing circle, fits the reach ({reach:.0f} m)",
        ),
        Line2D(
            [], [], color=_colour(0), lw=1.8, ls=UNCOVERABLE_LS, label="enclosing circle wider than the reach"
        ),
        Line2D(
            [], [], ls="", marker="+", color="black", ms=7, label="cluster centre, ID C<k> as in the table"
        ),
    ]
    if deployment.association != "cluster":  # the ablation: UAV areas are whole regions
        for g, ((x, y), r) in enumerate(zip(deployment.area_xy_m, deployment.area_radius_m)):
            ax.add_patch(Circle((x, y), max(r, 1.0), fill=False, ec=_colour(g), lw=1.0, ls="-.", zorder=4))
        handles.append(
            Line2D([], [], color=_colour(0), lw=1.0, ls="-.", label="UAV area (a crashed TBS's region)")
        )

    # UAVs
    if trajectories_m is not None and len(trajectories_m) > 1:
        for n in range(trajectories_m.shape[1]):
            ax.plot(*trajectories_m[:, n, :2].T, lw=TRAJECTORY_LW, c=_colour(n), alpha=0.9, zorder=7)
        handles.append(
            Line2D([], [], color="black", lw=TRAJECTORY_LW, label="UAV k's trajectory (its own colour)")
        )
    if uav_positions_m is not None:
        draw_uavs(ax, uav_positions_m)
        handles.append(
            Line2D([], [], ls="", marker="*", color="black", mec="black", ms=9, label="UAV k (its number)")
        )

    x0, x1, y0, y1 = map_extent_m(deployment)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    if legend:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)


def render_rgb(sim: Any, size_px: int = 640) -> NDArray[np.uint8]:
    """An (H, W, 3) uint8 image of the simulator's current state and trajectories."""
    fig, ax = _figure_and_axes((size_px / 100, size_px / 100), 100)
    traj = sim.grid.position_m(np.asarray(sim.trajectory)) if sim.trajectory else None
    state = sim.network_state()
    draw_map(
        ax,
        sim.deployment,
        sim.positions_m(),
        traj,
        state.served,
        title=f"step {sim.stats.steps}, coverage {sim.stats.coverage:.0%}",
        sweep=False,
        legend=False,
    )
    fig.tight_layout()
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def _save_png(fig: Figure, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")


def save_map(deployment: Deployment, path: str | Path, title: str | None = None) -> None:
    """Write the cluster map (the paper's Fig. 7) to a PNG, atomically."""
    fig, ax = _figure_and_axes((10.5, 7), 110)
    draw_map(ax, deployment, title=title)
    _save_png(fig, path)


# ----------------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class EpisodeTrace:
    """One episode, step by step (index 0 is the start).

    Attributes:
        positions_m: (T+1, N, 3) UAV positions (m).
        served: (T+1, M) which UEs are served (by a TBS or a UAV).
        coverage: (T+1,) fraction of the discovered UEs served.
        system_reward: (T+1,) r_sys of each step (the start's included).
    """

    positions_m: NDArray[np.float64]
    served: NDArray[np.bool_]
    coverage: NDArray[np.float64]
    system_reward: NDArray[np.float64]

    @property
    def steps(self) -> int:
        return len(self.coverage) - 1


def record_episode(agent: Any, simulator: Any, seed: int | None = None) -> EpisodeTrace:
    """Play one greedy episode of ``agent`` on a copy of ``simulator`` and keep every step."""
    sim = Simulator(scenario=simulator.scenario, deployment=simulator.deployment, record_trajectory=False)
    result = sim.reset(seed=seed)
    agent.reset_episode(sim)
    pos, served, cov, rew = [], [], [], []

    def keep(r: Any) -> None:
        pos.append(sim.positions_m().copy())
        served.append(sim.network_state().served.copy())
        cov.append(float(sim.coverage(r.served)))
        rew.append(float(r.system_reward))

    keep(result)
    while not sim.done:
        keep(sim.step(agent.act(agent.observe(sim), sim)))
    return EpisodeTrace(np.array(pos), np.array(served), np.array(cov), np.array(rew))


def save_episode_png(deployment: Deployment, trace: EpisodeTrace, path: str | Path, title: str = "") -> None:
    """The whole episode on one map: trajectories, the final positions and who is served at the end."""
    fig, ax = _figure_and_axes((10.5, 7), 110)
    head = f"{title}: " if title else ""
    draw_map(
        ax,
        deployment,
        trace.positions_m[-1],
        trace.positions_m,
        trace.served[-1],
        title=f"{head}{trace.steps} steps, final coverage {trace.coverage[-1]:.0%} "
        f"(start {trace.coverage[0]:.0%}, best {trace.coverage.max():.0%})",
        sweep=False,
    )
    _save_png(fig, path)


def save_episode_animation(
    deployment: Deployment,
    trace: EpisodeTrace,
    path: str | Path,
    fps: int = 10,
    max_frames: int = 120,
    title: str = "",
) -> int:
    """The episode as an animated GIF (matplotlib's pillow writer); returns the number of frames.

    Long episodes are shown every k-th step (k chosen so there are at most ``max_frames``
    frames, the last step always included).
    """
    import os

    from matplotlib.animation import PillowWriter

    k = max(1, int(np.ceil((trace.steps + 1) / max_frames)))
    frames = list(range(0, trace.steps + 1, k))
    if frames[-1] != trace.steps:
        frames.append(trace.steps)
    sc = deployment.scenario
    targets = deployment.target_users
    colours = np.array([_colour(g) for g in deployment.target_group]).reshape(-1, 4)
    size, dpi = (9.6, 6.0), 80
    # the static map is drawn once, to an image; each frame draws only what moves on top of it
    fig, ax = _figure_and_axes(size, dpi)
    fig.subplots_adjust(left=0.08, right=0.64, bottom=0.09, top=0.93)
    draw_map(  # empty UAV positions and paths: their legend entries, nothing drawn
        ax,
        deployment,
        np.zeros((0, 3)),
        np.zeros((2, 0, 3)),
        served=np.zeros(sc.n_users, dtype=bool),
        sweep=False,
    )
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    box, xlim, ylim = ax.get_position(), ax.get_xlim(), ax.get_ylim()
    fig = _new_figure(size, dpi)
    fig.figimage(background, origin="upper", zorder=-10)  # pixel for pixel, no resampling
    ax = fig.add_axes((box.x0, box.y0, box.width, box.height))
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    ax.axis("off")
    ax.patch.set_alpha(0.0)
    ax.set_zorder(5)
    ues = ax.scatter(*sc.users_xy_m[targets].T, s=12, facecolors=colours, edgecolors=colours, lw=0.8)
    n = trace.positions_m.shape[1]
    lines = [ax.plot([], [], lw=TRAJECTORY_LW, c=_colour(u))[0] for u in range(n)]
    stars, labels = draw_uavs(ax, trace.positions_m[0])
    head = f"{title}: " if title else ""
    caption = fig.text(0.07, 0.95, "", fontsize=9)

    def update(t: int) -> list[Any]:
        ok = trace.served[t][targets]
        face = colours.copy()
        face[~ok] = (1.0, 1.0, 1.0, 0.0)
        ues.set_facecolors(face)
        stars.set_offsets(trace.positions_m[t, :, :2])
        for u, label in enumerate(labels):
            label.xy = tuple(trace.positions_m[t, u, :2])
        for u, line in enumerate(lines):
            line.set_data(trace.positions_m[: t + 1, u, 0], trace.positions_m[: t + 1, u, 1])
        caption.set_text(
            f"{head}step {t}/{trace.steps}, coverage {trace.coverage[t]:.0%} "
            "(filled: served, hollow: unserved)"
        )
        return [ues, stars, caption, *lines, *labels]

    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp:
        gif = str(tmp) + ".gif"  # the writer picks the format from the suffix
        with writer.saving(fig, gif, dpi):
            for t in frames:
                update(t)
                writer.grab_frame()
        os.replace(gif, tmp)
    return len(frames)
