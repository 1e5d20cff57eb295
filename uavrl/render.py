"""Matplotlib maps of a scenario: TBSs, UEs, clusters, UAV areas, positions and trajectories."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from uavrl.deployment import Deployment  # noqa: E402

CLUSTER_CMAP = "tab20"


def draw_map(
    ax: plt.Axes,
    deployment: Deployment,
    uav_positions_m: NDArray[np.float64] | None = None,
    trajectories_m: NDArray[np.float64] | None = None,
    served: NDArray[np.bool_] | None = None,
    title: str | None = None,
) -> None:
    """Draw the map on ``ax``.

    ``served`` (one flag per UE) fills served targets and leaves the others hollow;
    ``trajectories_m`` is (steps, N, 3).
    """
    sc = deployment.scenario
    cfg = sc.config
    w, h = sc.world_size_m
    cs = sc.connection_state()
    ax.scatter(*sc.users_xy_m[cs == 1].T, s=4, c="black", label="UE served by a TBS")
    cmap = plt.get_cmap(CLUSTER_CMAP)
    targets = deployment.target_users
    colours = cmap(deployment.target_group % cmap.N)
    if served is None:
        ax.scatter(*sc.users_xy_m[targets].T, s=8, c=colours, label="discovered UE (cluster colour)")
    else:
        ok = served[targets]
        ax.scatter(*sc.users_xy_m[targets[ok]].T, s=10, c=colours[ok], label="UE served by a UAV")
        ax.scatter(
            *sc.users_xy_m[targets[~ok]].T,
            s=10,
            facecolors="none",
            edgecolors=colours[~ok],
            label="unserved UE",
        )
    undiscovered = np.flatnonzero((cs == 0) & ~deployment.sweep.discovered)
    if len(undiscovered):
        ax.scatter(*sc.users_xy_m[undiscovered].T, s=8, c="grey", marker="x", label="undiscovered UE")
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
            f"TBS{j} {'on' if ok else 'crashed'}",
            (x, y),
            textcoords="offset points",
            xytext=(4, 4),
            fontsize=7,
        )
    for n, ((x, y), r) in enumerate(zip(deployment.area_xy_m, deployment.area_radius_m)):
        ax.add_patch(Circle((x, y), max(r, 1.0), fill=False, ec=cmap(n % cmap.N), lw=1.0, alpha=0.8))
    if trajectories_m is not None and len(trajectories_m) > 1:
        for n in range(trajectories_m.shape[1]):
            ax.plot(*trajectories_m[:, n, :2].T, lw=0.8, c=cmap(n % cmap.N), alpha=0.9)
    if uav_positions_m is not None:
        ax.scatter(*uav_positions_m[:, :2].T, s=40, c="blue", marker="*", zorder=6, label="UAV")
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=6, markerscale=1.5)


def render_rgb(sim: Simulator, size_px: int = 640) -> NDArray[np.uint8]:  # noqa: F821
    """An (H, W, 3) uint8 image of the simulator's current state and trajectories."""
    fig, ax = plt.subplots(figsize=(size_px / 100, size_px / 100), dpi=100)
    try:
        traj = sim.grid.position_m(np.asarray(sim.trajectory)) if sim.trajectory else None
        state = sim.network_state()
        draw_map(
            ax,
            sim.deployment,
            sim.positions_m(),
            traj,
            state.served,
            title=f"step {sim.stats.steps}, coverage {sim.stats.coverage:.0%}",
        )
        fig.tight_layout()
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    finally:
        plt.close(fig)


def save_map(deployment: Deployment, path: str | Path, title: str | None = None) -> None:
    """Write the cluster map (the paper's Fig. 7) to a PNG, atomically."""
    from uavrl.io import atomic_path

    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    try:
        draw_map(ax, deployment, title=title)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
