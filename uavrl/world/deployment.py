"""From a scenario to a UAV deployment: sweep, cluster, one UAV and one area per cluster.

``plan_deployment`` runs Algorithm 1 of the paper: the zigzag sweep discovers the UEs with
cs_m = 0, BIRCH clusters them, every cluster gets a UAV whose area S_n is the cluster's minimal
enclosing circle, and M_total_n is the cluster's size.

With ``clustering.method = "region"`` (the "without BIRCH" ablation of Fig. 10, which the paper
does not define) the same number of UAVs per crashed TBS as BIRCH would give roams the enclosing
circle of all the discovered UEs of that crashed TBS, every UE associates with the nearest UAV in
range, and M_total_n is the UAV's equal share of its region's UEs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavrl.core.errors import ConfigError, UavrlError
from uavrl.core.geometry import minimal_enclosing_circle
from uavrl.world.clustering import (
    birch_clusters,
    enclosing_circles,
    oversized_clusters,
    split_oversized_clusters,
)
from uavrl.world.discovery import Sweep, swath_half_width_m, zigzag_sweep
from uavrl.world.scenario import Scenario


class NothingToServeError(UavrlError):
    """The scenario has no discovered unserved UE, so there is nothing for a UAV to do."""


@dataclass(frozen=True)
class Deployment:
    """Who the UAVs serve and where they may fly.

    Attributes:
        scenario: the scenario.
        sweep: the zigzag sweep that discovered the targets.
        association: ``"cluster"`` (UE served by its cluster's UAV) or ``"nearest"`` (ablation).
        target_users: (T,) indices (into the scenario's UEs) of the discovered UEs.
        target_owner: (T,) the UAV of each target's cluster (``"cluster"``), -1 for ``"nearest"``.
        target_group: (T,) the cluster (or region) of each target, for display.
        area_xy_m: (N, 2) centre of each UAV's area S_n.
        area_radius_m: (N,) radius of each UAV's area.
        m_total: (N,) M_total_n, the number of UEs UAV n must serve (a share in ``"nearest"``).
        uav_region: (N,) the crashed TBS each UAV works for.
        circles: (K, 3) enclosing circles of the clusters (x, y, radius; m).
        oversized: indices of clusters wider than a UAV can reach from its lowest altitude.
        reach_m: horizontal reach of a UAV at its lowest altitude.
        memo: what the world computes of this deployment's family and keeps to hand out again (a
            failed TBS's deployment, the TBS node tables). Shared by every deployment derived from
            it with ``dataclasses.replace`` (a replace passes the same dict on), so the copies of a
            layout in a batch and every episode on it share one; held by the world's own objects
            only, never by a module global, so a learning-track agent that reads the process's
            globals finds no world in it (:mod:`uavrl.agents.env_view`). Not compared, not shown.
    """

    scenario: Scenario
    sweep: Sweep
    association: str
    target_users: NDArray[np.int64]
    target_owner: NDArray[np.int64]
    target_group: NDArray[np.int64]
    area_xy_m: NDArray[np.float64]
    area_radius_m: NDArray[np.float64]
    m_total: NDArray[np.float64]
    uav_region: NDArray[np.int64]
    circles: NDArray[np.float64]
    oversized: NDArray[np.int64]
    reach_m: float
    memo: dict[Any, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_uavs(self) -> int:
        return len(self.area_radius_m)

    @property
    def n_targets(self) -> int:
        return len(self.target_users)

    @property
    def targets_xy_m(self) -> NDArray[np.float64]:
        """(T, 2) the targets' positions (m)."""
        return self.scenario.users_xy_m[self.target_users]


def nearest_crashed_tbs(scenario: Scenario, xy_m: NDArray[np.float64]) -> NDArray[np.int64]:
    """For each point of ``xy_m`` (P, 2; m), the index of the nearest crashed TBS."""
    crashed = np.flatnonzero(~scenario.tbs_working)
    d = np.hypot(*(xy_m[:, None, :] - scenario.tbs_xy_m[crashed][None, :, :]).transpose(2, 0, 1))
    return crashed[np.argmin(d, axis=1)]


def plan_deployment(scenario: Scenario) -> Deployment:
    """Sweep, cluster and assign UAVs for ``scenario`` (deterministic: no randomness)."""
    cfg = scenario.config
    sweep = zigzag_sweep(scenario)
    targets = np.flatnonzero(sweep.discovered)
    if len(targets) == 0:
        working = int(scenario.tbs_working.sum())
        raise NothingToServeError(
            f"nothing to serve: {working} of {scenario.n_tbs} TBSs work and the sweep discovered "
            "no UE with cs_m = 0, so no UAV is needed (crash a TBS in tbs.states)"
        )
    xy = scenario.users_xy_m[targets]
    reach = swath_half_width_m(cfg.uav.coverage_m, cfg.uav.altitude_min_m, cfg.users.height_m)
    threshold = cfg.clustering.threshold_m or cfg.uav.coverage_m
    if cfg.clustering.n_uavs is not None and cfg.clustering.n_uavs > len(targets):
        raise ConfigError(
            "clustering.n_uavs",
            cfg.clustering.n_uavs,
            f"an integer <= {len(targets)}, the UEs the sweep discovered (one UAV per cluster)",
        )
    labels = birch_clusters(xy, threshold, cfg.clustering.branching_factor, cfg.clustering.n_uavs)
    if cfg.clustering.split_oversized:
        labels = split_oversized_clusters(xy, labels, reach)
    circles = enclosing_circles(xy, labels)
    oversized = oversized_clusters(circles, reach)
    cluster_region = nearest_crashed_tbs(scenario, circles[:, :2])

    if cfg.clustering.method == "birch":
        return Deployment(
            scenario=scenario,
            sweep=sweep,
            association="cluster",
            target_users=targets,
            target_owner=labels,
            target_group=labels,
            area_xy_m=circles[:, :2].copy(),
            area_radius_m=circles[:, 2].copy(),
            m_total=np.bincount(labels, minlength=len(circles)).astype(float),
            uav_region=cluster_region,
            circles=circles,
            oversized=oversized,
            reach_m=reach,
        )

    # "region": the ablation without clustering
    target_region = nearest_crashed_tbs(scenario, xy)
    regions = np.unique(target_region)
    area_xy, area_r, m_total, uav_region = [], [], [], []
    for j in regions:
        n_uav = max(1, int((cluster_region == j).sum()))
        members = xy[target_region == j]
        cx, cy, r = minimal_enclosing_circle(members)
        for _ in range(n_uav):
            area_xy.append((cx, cy))
            area_r.append(r)
            m_total.append(len(members) / n_uav)
            uav_region.append(j)
    group = np.searchsorted(regions, target_region)
    return Deployment(
        scenario=scenario,
        sweep=sweep,
        association="nearest",
        target_users=targets,
        target_owner=np.full(len(targets), -1, dtype=np.int64),
        target_group=group.astype(np.int64),
        area_xy_m=np.asarray(area_xy, dtype=float),
        area_radius_m=np.asarray(area_r, dtype=float),
        m_total=np.asarray(m_total, dtype=float),
        uav_region=np.asarray(uav_region, dtype=np.int64),
        circles=circles,
        oversized=oversized,
        reach_m=reach,
    )
