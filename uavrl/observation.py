"""Per-UAV observations, shared by every face (gymnasium, PettingZoo, SB3 VecEnv).

Modes:

- ``position``: exactly the paper's (and the tabular agent's) state s_n = (x_n, y_n, z_n), as the
  UAV's grid node scaled to [0, 1] over the world (ix / (nx - 1), iy / (ny - 1), iz / (L - 1)).
  A one-to-one map of the tabular state, so a network sees no more than a Q-table does. The
  coordinates are absolute, so one network shared by all UAVs can still tell them apart (their
  areas are where they are).
- ``rich``: the position and what a UAV base station can measure of its own cell, in [-1, 1]:
  offset to its area's centre over the area radius (2), its served fraction M_n / M_total_n, its
  associated fraction (UEs in range), the battery left, and the system's coverage. 9 features.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from uavrl.errors import ConfigError
from uavrl.simulator import Simulator

OBSERVATION_MODES = ("position", "rich")
FEATURES = {"position": 3, "rich": 9}


def check_mode(mode: str) -> str:
    """Validate an observation mode name."""
    if mode not in OBSERVATION_MODES:
        raise ConfigError("observation", mode, "one of: " + ", ".join(OBSERVATION_MODES))
    return mode


def observation_bounds(mode: str) -> tuple[float, float]:
    """(low, high) of every feature of ``mode``."""
    return (0.0, 1.0) if check_mode(mode) == "position" else (-1.0, 1.0)


def observe(sim: Simulator, mode: str) -> NDArray[np.float32]:
    """(N, F) observation of every UAV."""
    g = sim.grid
    pos = sim.positions
    position = pos * sim.grid.unit_scale
    if mode == "position":
        return position.astype(np.float32)
    check_mode(mode)
    dep = sim.deployment
    xy = pos[:, :2] * g.cell_m
    radius = np.maximum(dep.area_radius_m, g.cell_m)
    offset = (xy - dep.area_xy_m) / radius[:, None]
    n = sim.n_uavs
    served = sim.served / dep.m_total
    associated = sim.associated / dep.m_total
    battery = np.full(n, sim.battery / sim.battery_capacity)
    coverage = np.full(n, sim.coverage(sim.served))
    feats = np.column_stack([position, offset, served, associated, battery, coverage])
    return np.clip(feats, -1.0, 1.0).astype(np.float32)
