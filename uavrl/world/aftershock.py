"""Aftershocks: a working TBS fails during an episode; its UEs become unserved targets.

When the events happen (``aftershock.aftershock_mode``):

- ``schedule``: TBS ``schedule_tbs[k]`` fails at time ``schedule_s[k]`` (a TBS already down
  stays down; the event then changes nothing);
- ``poisson``: failures arrive as a Poisson process of rate ``rate_per_s`` (exponential gaps drawn
  from the simulator's generator at reset); each takes a working TBS chosen uniformly at random.

An event at time t acts at the first step whose end time is >= t.

What the system knows and does at the event (the choice made here, and why):

- the failed TBS's UEs are known at once: the core network knew whom the TBS served (no new
  zigzag sweep). A UE that another working TBS still reaches (eq. 5-6) stays with that TBS; the
  others (cs_m becomes 0) become targets at their current positions;
- the TBS goes silent: it no longer serves or interferes;
- ``response = "extend"`` (the default; "areas kept and targets added"): every new target joins
  the UAV whose area centre is nearest; a UAV that takes new targets keeps every node it could
  fly to and its area grows to the smallest circle holding its old area and all its targets, so no
  UAV is ever stranded outside its area and the fleet reacts without a re-plan. Its M_total_n
  grows by the number of targets it took. Cheap, and keeps what the agents learnt of their areas;
- ``response = "recluster"`` (the alternative, "re-clustering and UAV re-assignment"): every
  target, old and new, is clustered again by BIRCH into as many clusters as there are UAVs (the
  fleet does not grow mid-episode); UAVs are matched to the new clusters by the least total
  distance (Hungarian method, scipy); a UAV's new area is the smallest circle holding its new
  cluster and its current position, so it can fly there. M_total_n becomes the size of its new
  cluster.

In both, sum_n M_total_n (the targets) grows by the number of UEs the failure left unserved, and
coverage is over the larger target set.

Recovery (``aftershock.repair_s`` > 0, off by default): a TBS an aftershock took down works again
``repair_s`` seconds after it failed; every target a working TBS then serves (at its position
then) leaves the target set and its UAV's M_total_n drops by one; the areas are kept, so no UAV
loses a node it could fly to (:func:`apply_recovery`). Without walking, exactly the UEs the
failure left unserved are served by the TBS again.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config
from uavrl.core.geometry import minimal_enclosing_circle
from uavrl.world.clustering import enclosing_circles, oversized_clusters, relabel_in_order
from uavrl.world.deployment import Deployment
from uavrl.world.scenario import Scenario

_POLYGON = 64  # vertices of the polygon that stands for an old area (circumscribed, so it holds it)


@dataclasses.dataclass(frozen=True)
class AftershockEvent:
    """One failure: TBS ``tbs`` goes down at ``time_s`` (s)."""

    time_s: float
    tbs: int


def plan_events(config: Config, rng: np.random.Generator, horizon_s: float) -> list[AftershockEvent]:
    """The failures of one episode of ``horizon_s`` seconds, in time order.

    Poisson events get their TBS at :func:`pick_tbs` time (``tbs = -1`` here), because which TBSs
    still work depends on the events before.
    """
    shock = config.aftershock
    if shock.aftershock_mode == "none":
        return []
    if shock.aftershock_mode == "schedule":
        pairs = sorted(zip(shock.schedule_s, shock.schedule_tbs))
        return [AftershockEvent(float(t), int(j)) for t, j in pairs if t <= horizon_s]
    events, t = [], 0.0
    while True:
        t += float(rng.exponential(1.0 / shock.rate_per_s))
        if t > horizon_s:
            return events
        events.append(AftershockEvent(t, -1))


def pick_tbs(event: AftershockEvent, working: NDArray[np.bool_], rng: np.random.Generator) -> int:
    """The TBS an event takes down: its own, or a uniformly random working one (-1: none left)."""
    if event.tbs >= 0:
        return event.tbs
    alive = np.flatnonzero(working)
    return int(alive[rng.integers(len(alive))]) if len(alive) else -1


_KEPT = 256  # entries of each cache below (each a few small arrays)
_STATES: dict[tuple[int, bytes], tuple[Config, Config]] = {}


def _with_states(config: Config, working: NDArray[np.bool_]) -> Config:
    """``config`` with ``tbs.states`` set to ``working`` (configs are frozen, so the few that an
    episode's failures and repairs lead to are built once and handed out again)."""
    key = (id(config), working.tobytes())
    hit = _STATES.get(key)
    if hit is not None and hit[0] is config:
        return hit[1]
    new = config.with_overrides({"tbs.states": [int(w) for w in working]})
    _STATES[key] = (config, new)
    while len(_STATES) > _KEPT:
        _STATES.pop(next(iter(_STATES)))
    return new


def fail_tbs(scenario: Scenario, tbs: int) -> Scenario:
    """The scenario with TBS ``tbs`` down (its config's ``tbs.states`` updated to match)."""
    working = scenario.tbs_working.copy()
    working[tbs] = False
    return dataclasses.replace(scenario, config=_with_states(scenario.config, working), tbs_working=working)


def newly_unserved(before: Scenario, after: Scenario) -> NDArray[np.int64]:
    """Indices of the UEs a working TBS served before and none serves after."""
    return np.flatnonzero((before.serving_tbs() >= 0) & (after.serving_tbs() < 0))


_GROWN: dict[bytes, tuple[float, float, float]] = {}


def _grown_area(centre_r: NDArray[np.float64], points: NDArray[np.float64]) -> tuple[float, float, float]:
    """The smallest circle holding the disc ``centre_r`` (x, y, r) and ``points``.

    A function of the numbers alone, kept for the last few: the copies of a layout in a batch,
    and other episodes of the same failures, grow the same areas by the same UEs (the walkers do
    not change them)."""
    centre_r = np.ascontiguousarray(centre_r, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    key = centre_r.tobytes() + points.tobytes()
    hit = _GROWN.get(key)
    if hit is not None:
        return hit
    cx, cy, r = centre_r
    phi = 2.0 * np.pi * np.arange(_POLYGON) / _POLYGON
    rim = (r / np.cos(np.pi / _POLYGON)) * np.stack([np.cos(phi), np.sin(phi)], axis=1) + (cx, cy)
    circle = minimal_enclosing_circle(np.vstack([rim, points]))
    _GROWN[key] = circle
    while len(_GROWN) > _KEPT:
        _GROWN.pop(next(iter(_GROWN)))
    return circle


def extend(deployment: Deployment, scenario: Scenario, new_users: NDArray[np.int64]) -> Deployment:
    """Areas kept, targets added: each new target joins the UAV with the nearest area centre."""
    if deployment.association != "cluster":
        return _extend_nearest(deployment, scenario, new_users)
    xy_new = scenario.users_xy_m[new_users]
    d = np.hypot(*(xy_new[:, None, :] - deployment.area_xy_m[None, :, :]).transpose(2, 0, 1))
    owner_new = np.argmin(d, axis=1).astype(np.int64)
    targets = np.concatenate([deployment.target_users, new_users])
    owner = np.concatenate([deployment.target_owner, owner_new])
    area_xy = deployment.area_xy_m.copy()
    area_r = deployment.area_radius_m.copy()
    for n in np.unique(owner_new):
        circle = np.array([area_xy[n, 0], area_xy[n, 1], area_r[n]])
        cx, cy, r = _grown_area(circle, xy_new[owner_new == n])
        area_xy[n], area_r[n] = (cx, cy), r
    return _with_targets(deployment, scenario, targets, owner, area_xy, area_r)


def _extend_nearest(deployment: Deployment, scenario: Scenario, new_users: NDArray[np.int64]) -> Deployment:
    """The "nearest" ablation: new targets go to the region whose UAVs' area centre is nearest."""
    xy_new = scenario.users_xy_m[new_users]
    d = np.hypot(*(xy_new[:, None, :] - deployment.area_xy_m[None, :, :]).transpose(2, 0, 1))
    uav = np.argmin(d, axis=1)
    area_xy = deployment.area_xy_m.copy()
    area_r = deployment.area_radius_m.copy()
    m_total = deployment.m_total.copy()
    region = deployment.uav_region
    for j in np.unique(region[uav]):
        mates = np.flatnonzero(region == j)
        pts = xy_new[region[uav] == j]
        circle = np.array([area_xy[mates[0], 0], area_xy[mates[0], 1], area_r[mates[0]]])
        cx, cy, r = _grown_area(circle, pts)
        area_xy[mates], area_r[mates] = (cx, cy), r
        m_total[mates] += len(pts) / len(mates)
    group = np.concatenate(
        [deployment.target_group, deployment.target_group.max() + 1 + np.zeros(len(new_users), int)]
    )
    return dataclasses.replace(
        deployment,
        scenario=scenario,
        target_users=np.concatenate([deployment.target_users, new_users]),
        target_owner=np.full(len(deployment.target_users) + len(new_users), -1, dtype=np.int64),
        target_group=group.astype(np.int64),
        area_xy_m=area_xy,
        area_radius_m=area_r,
        m_total=m_total,
    )


def recluster(
    deployment: Deployment,
    scenario: Scenario,
    new_users: NDArray[np.int64],
    uav_xy_m: NDArray[np.float64],
) -> Deployment:
    """BIRCH again into N clusters over every target; UAVs matched to clusters by least distance."""
    from scipy.optimize import linear_sum_assignment
    from sklearn.cluster import Birch

    if deployment.association != "cluster":
        return _extend_nearest(deployment, scenario, new_users)
    n = deployment.n_uavs
    targets = np.concatenate([deployment.target_users, new_users])
    xy = scenario.users_xy_m[targets]
    cfg = scenario.config.clustering
    threshold = cfg.threshold_m or scenario.config.uav.coverage_m
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labels = None
        for shrink in (1.0, 0.5, 0.25, 0.125, 0.0625):  # enough subclusters for N clusters
            model = Birch(threshold=threshold * shrink, branching_factor=cfg.branching_factor, n_clusters=n)
            labels = model.fit_predict(xy)
            if len(np.unique(labels)) == n:
                break
    labels = relabel_in_order(labels.astype(np.int64))
    k = int(labels.max()) + 1
    circles = enclosing_circles(xy, labels)
    cost = np.hypot(*(uav_xy_m[:, None, :2] - circles[None, :, :2]).transpose(2, 0, 1))  # (N, K)
    uav_of, cluster_of = linear_sum_assignment(cost)
    owner_of_cluster = np.full(k, -1, dtype=np.int64)
    owner_of_cluster[cluster_of] = uav_of
    area_xy = deployment.area_xy_m.copy()
    area_r = deployment.area_radius_m.copy()
    for c, u in zip(cluster_of, uav_of):
        cx, cy, r = minimal_enclosing_circle(np.vstack([xy[labels == c], uav_xy_m[u, :2]]))
        area_xy[u], area_r[u] = (cx, cy), r
    owner = owner_of_cluster[labels]
    if (owner < 0).any():  # more clusters than UAVs cannot happen with n_clusters = N
        raise RuntimeError("re-clustering left a cluster without a UAV")
    return _with_targets(deployment, scenario, targets, owner, area_xy, area_r)


_FAILED_KEPT = 64  # failed deployments kept per family of deployments (Deployment.memo)


def apply_failure(
    deployment: Deployment, tbs: int, uav_xy_m: NDArray[np.float64]
) -> tuple[Deployment, NDArray[np.int64]]:
    """The deployment after TBS ``tbs`` fails, and the UEs the failure left unserved.

    ``uav_xy_m``: (N, 2 or 3) the UAVs' current positions (m), for the re-assignment. With the
    ``extend`` response the result depends on the deployment and the TBS alone (deployments are
    never changed in place), so the last few are kept and the same objects handed out again:
    the copies of a layout in a batch, and every episode of a scheduled aftershock, build each
    failed deployment once. They are kept in the deployment family's own ``memo`` (shared by the
    deployments derived from one layout's), not in a module global: what the world builds stays
    reachable from the world only.
    """
    if deployment.scenario.config.aftershock.response == "recluster":
        return _apply_failure(deployment, tbs, uav_xy_m)
    kept = deployment.memo.setdefault("failed", {})
    key = (id(deployment), int(tbs))
    hit = kept.get(key)
    if hit is not None and hit[0] is deployment:
        return hit[1], hit[2]
    failed, new_users = _apply_failure(deployment, tbs, uav_xy_m)
    kept[key] = (deployment, failed, new_users)
    while len(kept) > _FAILED_KEPT:
        kept.pop(next(iter(kept)))
    return failed, new_users


def _apply_failure(
    deployment: Deployment, tbs: int, uav_xy_m: NDArray[np.float64]
) -> tuple[Deployment, NDArray[np.int64]]:
    before = deployment.scenario
    if not before.tbs_working[tbs]:
        return deployment, np.empty(0, dtype=np.int64)
    after = fail_tbs(before, tbs)
    new_users = np.setdiff1d(newly_unserved(before, after), deployment.target_users)  # never twice
    if before.config.aftershock.response == "recluster":
        return recluster(deployment, after, new_users, np.asarray(uav_xy_m, dtype=float)), new_users
    return extend(deployment, after, new_users), new_users


def restore_tbs(scenario: Scenario, tbs: int) -> Scenario:
    """The scenario with TBS ``tbs`` working again (its config's ``tbs.states`` updated to match)."""
    working = scenario.tbs_working.copy()
    working[tbs] = True
    return dataclasses.replace(scenario, config=_with_states(scenario.config, working), tbs_working=working)


def apply_recovery(deployment: Deployment, tbs: int) -> tuple[Deployment, NDArray[np.int64]]:
    """The deployment after TBS ``tbs`` works again, and the UEs it took back (user indices).

    Every target a working TBS now serves (eq. 5-6 at its current position) leaves the target
    set; its UAV's M_total_n drops by one (the ``nearest`` ablation: its region's UAVs share the
    drop). The areas are kept (no UAV loses a node it could fly to).
    """
    before = deployment.scenario
    if before.tbs_working[tbs]:
        return deployment, np.empty(0, dtype=np.int64)
    after = restore_tbs(before, tbs)
    served = after.serving_tbs()[deployment.target_users] >= 0
    back = deployment.target_users[served]
    keep = ~served
    if deployment.association == "cluster":
        owner = deployment.target_owner[keep]
        m_total = np.bincount(owner, minlength=deployment.n_uavs).astype(float)
    else:  # as extend's "nearest" ablation added them: to the region of the nearest area centre
        owner = deployment.target_owner[keep]
        m_total = deployment.m_total.copy()
        region = deployment.uav_region
        xy = after.users_xy_m[back]
        d = np.hypot(*(xy[:, None, :] - deployment.area_xy_m[None, :, :]).transpose(2, 0, 1))
        for uav in np.argmin(d, axis=1):
            mates = np.flatnonzero(region == region[uav])
            m_total[mates] -= 1.0 / len(mates)
        m_total = np.maximum(m_total, 0.0)
    dep = dataclasses.replace(
        deployment,
        scenario=after,
        target_users=deployment.target_users[keep],
        target_owner=owner,
        target_group=deployment.target_group[keep],
        m_total=m_total,
    )
    return dep, back


def _with_targets(deployment, scenario, targets, owner, area_xy, area_r):
    """``deployment`` with new targets, their owners and the UAV areas (centres m, radii m);
    M_total_n is each UAV's new target count."""
    circles = np.concatenate([area_xy, area_r[:, None]], axis=1)
    return dataclasses.replace(
        deployment,
        scenario=scenario,
        target_users=targets,
        target_owner=owner,
        target_group=owner.copy(),
        area_xy_m=area_xy,
        area_radius_m=area_r,
        m_total=np.bincount(owner, minlength=deployment.n_uavs).astype(float),
        circles=circles,
        oversized=oversized_clusters(circles, deployment.reach_m),
    )
