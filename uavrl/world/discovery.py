"""Zigzag (lawn-mower) discovery of the unserved UEs (paper Fig. 3, Algorithm 1 line 1).

A UAV sweeps the cell of every crashed TBS at the sweep altitude h in parallel lines; at that
altitude it reaches UEs within the horizontal swath half-width w = sqrt(d_thruav^2 - (h - h_m)^2),
so lines 2w apart (at most) leave no gap. UEs with cs_m = 0 within w of the flown path answer the
broadcast and are discovered; only they are clustered and served.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavrl.core.geometry import point_polyline_distance_m
from uavrl.world.scenario import Scenario


@dataclass(frozen=True)
class Sweep:
    """The result of the zigzag sweep.

    Attributes:
        path_xy_m: (K, 2) vertices of the flown path, in order.
        altitude_m: the sweep altitude.
        swath_half_width_m: w, the horizontal reach at that altitude.
        line_spacing_m: distance between adjacent sweep lines.
        discovered: (M,) True for the UEs with cs_m = 0 that the sweep reached.
        length_m: path length.
        flight_time_s: length / cruise speed.
    """

    path_xy_m: NDArray[np.float64]
    altitude_m: float
    swath_half_width_m: float
    line_spacing_m: float
    discovered: NDArray[np.bool_]
    length_m: float
    flight_time_s: float


def swath_half_width_m(coverage_m: float, altitude_m: float, user_height_m: float) -> float:
    """Horizontal reach sqrt(d_thruav^2 - (h - h_m)^2) of a UAV at ``altitude_m`` (m)."""
    dh = altitude_m - user_height_m
    return math.sqrt(max(coverage_m * coverage_m - dh * dh, 0.0))


def zigzag_path_m(
    bounds_m: tuple[float, float, float, float], spacing_max_m: float
) -> tuple[NDArray[np.float64], float]:
    """Lawn-mower vertices (m) over a rectangle (x0, y0, x1, y1; m) and the line spacing used (m).

    Lines run along x; there are n = ceil(height / spacing_max) of them, evenly spaced at
    height / n, the first and last half a spacing inside the rectangle, so every point of the
    rectangle is within spacing / 2 of a line. Odd lines run back (the zigzag).
    """
    x0, y0, x1, y1 = bounds_m
    height = y1 - y0
    n_lines = max(1, math.ceil(height / spacing_max_m - 1e-12))
    spacing = height / n_lines
    vertices = []
    for k in range(n_lines):
        y = y0 + (k + 0.5) * spacing
        xs = (x0, x1) if k % 2 == 0 else (x1, x0)
        vertices += [(xs[0], y), (xs[1], y)]
    return np.asarray(vertices, dtype=float), spacing


def polyline_length_m(vertices: NDArray[np.float64]) -> float:
    """Total length of a polyline (m)."""
    if len(vertices) < 2:
        return 0.0
    return float(np.hypot(*np.diff(vertices, axis=0).T).sum())


def zigzag_sweep(scenario: Scenario) -> Sweep:
    """Sweep every crashed TBS's cell in index order and report what was discovered."""
    cfg = scenario.config
    altitude = cfg.uav.sweep_altitude_m or cfg.uav.altitude_min_m
    w = swath_half_width_m(cfg.uav.coverage_m, altitude, cfg.users.height_m)
    crashed = np.flatnonzero(~scenario.tbs_working)
    pieces = []
    spacing = 2.0 * w
    for j in crashed:
        verts, spacing = zigzag_path_m(scenario.tbs_cell_bounds_m(int(j)), 2.0 * w)
        pieces.append(verts)
    path = np.concatenate(pieces) if pieces else np.empty((0, 2))
    unserved = scenario.connection_state() == 0
    discovered = np.zeros(scenario.n_users, dtype=bool)
    if len(path) and unserved.any():
        dist = point_polyline_distance_m(scenario.users_xy_m[unserved], path)
        discovered[np.flatnonzero(unserved)[dist <= w]] = True
    length = polyline_length_m(path)
    return Sweep(
        path_xy_m=path,
        altitude_m=float(altitude),
        swath_half_width_m=w,
        line_spacing_m=float(spacing),
        discovered=discovered,
        length_m=length,
        flight_time_s=length / cfg.uav.speed_mps,
    )
