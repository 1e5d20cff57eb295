"""The world's changes during an episode: walking targets, aftershocks, the energy battery.

:class:`WorldDynamics` holds the state that the static simulator does not: the episode clock
(``steps x step_s`` seconds), the mobility model of the targets, the planned aftershocks and each
UAV's energy. After every step it advances the clock, walks the targets, fires the aftershocks
that are due and charges each UAV the energy of its move, and says what changed
(:class:`WorldStep`): the deployment (UE positions, TBS states, targets, areas, M_total_n), and
whether the targets only moved or their set changed.

Cluster membership follows the UEs: a target whose grid node leaves its UAV's area for another
UAV's area joins that UAV (both M_total_n change); one that walks out of every area stays with
its UAV (it must be fetched). Walkers stay in the TBS cell they started in, which in the paper's
geometry (coverage 2400 m < half a 5200 m cell) keeps every target out of working TBSs' reach.

Randomness comes only from the generator passed in (the simulator's).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uavrl.aftershock import AftershockEvent, apply_failure, pick_tbs, plan_events
from uavrl.config import Config
from uavrl.deployment import Deployment
from uavrl.energy import EnergyModel, step_duration_s
from uavrl.mobility import GroupMobility, RandomWaypoint, cell_bounds_m, make_mobility, network_xy_m


@dataclass
class WorldStep:
    """What one step of the world changed.

    Attributes:
        deployment: the deployment after the step (the same object when nothing changed).
        targets_moved: some target's network position changed (same target set).
        targets_changed: the target set, owners, areas, M_total_n or TBS states changed.
        energy_j: (N,) energy each UAV spent this step (J); zeros with the step battery.
        depleted: some UAV's energy is spent (the episode ends).
        failed_tbs: TBSs that failed this step.
    """

    deployment: Deployment
    targets_moved: bool = False
    targets_changed: bool = False
    energy_j: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    depleted: bool = False
    failed_tbs: list[int] = field(default_factory=list)


def has_dynamics(config: Config) -> bool:
    """Whether anything in the world changes during an episode under ``config``."""
    return (
        config.mobility.user_model != "static"
        or config.aftershock.aftershock_mode != "none"
        or config.energy.battery_model != "steps"
    )


def with_user_positions(
    deployment: Deployment, users: NDArray[np.int64], xy_m: NDArray[np.float64]
) -> Deployment:
    """The deployment whose scenario has UEs ``users`` at ``xy_m`` (m)."""
    sc = deployment.scenario
    xy = sc.users_xy_m.copy()
    xy[users] = xy_m
    return dataclasses.replace(deployment, scenario=dataclasses.replace(sc, users_xy_m=xy))


def follow_membership(deployment: Deployment) -> Deployment:
    """Targets that left their UAV's area for another's join the nearest such area's UAV."""
    if deployment.association != "cluster":
        return deployment
    xy = deployment.targets_xy_m
    d = np.hypot(*(xy[:, None, :] - deployment.area_xy_m[None, :, :]).transpose(2, 0, 1))  # (T, N)
    inside = d <= deployment.area_radius_m[None, :] * (1 + 1e-12)
    owner = deployment.target_owner
    keep = inside[np.arange(len(owner)), owner] | ~inside.any(axis=1)
    if keep.all():
        return deployment
    nearest = np.argmin(np.where(inside, d, np.inf), axis=1)
    new_owner = np.where(keep, owner, nearest).astype(np.int64)
    return dataclasses.replace(
        deployment,
        target_owner=new_owner,
        target_group=new_owner.copy(),
        m_total=np.bincount(new_owner, minlength=deployment.n_uavs).astype(float),
    )


class WorldDynamics:
    """Time, mobility, aftershocks and energy of one simulator's episodes.

    Args:
        config: the configuration (its ``world``, ``energy``, ``mobility`` and ``aftershock``).
        horizon_steps: the episode's step limit (``uav.battery_steps``), for planning aftershocks.
    """

    def __init__(self, config: Config, horizon_steps: int) -> None:
        self.config = config
        self.step_s = step_duration_s(config)
        self.horizon_s = horizon_steps * self.step_s
        self.energy = (
            EnergyModel.from_config(config) if config.energy.battery_model == "rotary_wing" else None
        )
        self.cell_m = config.uav.grid_cell_m if config.users.on_grid else None
        self.time_s = 0.0
        self.mobility: RandomWaypoint | GroupMobility | None = None
        self.events: list[AftershockEvent] = []
        self.energy_left_j = np.zeros(0)
        self.energy_spent_j = np.zeros(0)
        self.failures: list[tuple[float, int]] = []

    @property
    def active(self) -> bool:
        return has_dynamics(self.config)

    def begin(self, deployment: Deployment, rng: np.random.Generator) -> None:
        """Start an episode on ``deployment`` (the episode's first, static state)."""
        self.time_s = 0.0
        crashed = np.flatnonzero(~deployment.scenario.tbs_working)
        self.mobility = make_mobility(self.config, deployment.targets_xy_m, crashed, rng)
        self.events = plan_events(self.config, rng, self.horizon_s)
        n = deployment.n_uavs
        full = self.energy.battery_j if self.energy is not None else 0.0
        self.energy_left_j = np.full(n, full)
        self.energy_spent_j = np.zeros(n)
        self.failures = []

    def advance(
        self,
        deployment: Deployment,
        actions: NDArray[np.int64],
        moved: NDArray[np.bool_],
        uav_xyz_m: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> WorldStep:
        """One step of the world after the UAVs' move; the step's UAV positions ``uav_xyz_m`` (m)."""
        self.time_s += self.step_s
        out = WorldStep(deployment=deployment, energy_j=np.zeros(deployment.n_uavs))
        if self.energy is not None:
            spent = self.energy.step_energy_j(actions, moved)
            self.energy_left_j -= spent
            self.energy_spent_j += spent
            out.energy_j = spent
            out.depleted = bool((self.energy_left_j <= 0.0).any())
        if self.mobility is not None:
            dep = out.deployment
            before = network_xy_m(self.mobility.xy_m, self.cell_m)
            after = network_xy_m(self.mobility.step(self.step_s, rng), self.cell_m)
            changed = (after != before).any(axis=1)
            if changed.any():
                dep = with_user_positions(dep, dep.target_users, after)
                member = follow_membership(dep)
                out.targets_changed |= member is not dep
                out.deployment, out.targets_moved = member, True
        while self.events and self.events[0].time_s <= self.time_s + 1e-9:
            event = self.events.pop(0)
            tbs = pick_tbs(event, out.deployment.scenario.tbs_working, rng)
            if tbs < 0:
                continue
            dep, new_users = apply_failure(out.deployment, tbs, uav_xyz_m)
            if dep is out.deployment:
                continue
            self.failures.append((self.time_s, tbs))
            out.failed_tbs.append(tbs)
            out.deployment, out.targets_changed = dep, True
            if self.mobility is not None and len(new_users):
                xy = dep.scenario.users_xy_m[new_users]
                self.mobility.add(xy, cell_bounds_m(self.config, xy), rng)
        return out
