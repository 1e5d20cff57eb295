"""The world's changes during an episode: walking targets, aftershocks, the energy battery.

:class:`DisasterWorld` (and :class:`EnergyWorld`, with the battery in joules) plug into the
simulator's world hook (:mod:`uavrl.world.hook`) and hold the state the static simulator does not: the
episode clock (``steps x step_s`` seconds), the mobility model of the targets, the planned
aftershocks and each UAV's energy. Before every step they advance the clock, walk the targets and
fire the aftershocks that are due, and hand the simulator the changed deployment (UE positions,
TBS states, targets, areas, M_total_n) with flags naming what changed; after it they charge each
UAV the energy of the move it made. :func:`world_for` picks the world a config asks for.

Cluster membership follows the UEs: a target whose grid node leaves its UAV's area for another
UAV's area joins that UAV (both M_total_n change); one that walks out of every area stays with
its UAV (it must be fetched). Walkers stay in the TBS cell they started in, which in the paper's
geometry (coverage 2400 m < half a 5200 m cell) keeps every target out of working TBSs' reach.

Randomness comes only from the generator passed in (the simulator's).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config
from uavrl.world.aftershock import AftershockEvent, apply_failure, apply_recovery, pick_tbs, plan_events
from uavrl.world.deployment import Deployment
from uavrl.world.energy import EnergyModel, step_duration_s
from uavrl.world.hook import World, WorldChange
from uavrl.world.mobility import GroupMobility, RandomWaypoint, cell_bounds_m, make_mobility, network_xy_m
from uavrl.world.scenario import Scenario

if TYPE_CHECKING:
    from uavrl.engine.simulator import Simulator


def has_dynamics(config: Config) -> bool:
    """Whether anything in the world changes during an episode under ``config``."""
    return (
        config.mobility.user_model != "static"
        or config.mobility.tbs_user_model != "static"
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


def coverage_discs(scenario: Scenario, serving: NDArray[np.int64]) -> NDArray[np.float64]:
    """(M, 3) cx, cy, r (m) of the horizontal disc within which TBS ``serving[i]`` serves a UE
    (eq. 5-6: the 3D distance at most ``tbs.coverage_m``)."""
    t = scenario.config.tbs
    dh = t.height_m - scenario.config.users.height_m
    r = np.sqrt(max(t.coverage_m**2 - dh * dh, 0.0)) * (1.0 - 1e-9)
    xy = scenario.tbs_xy_m[serving]
    return np.concatenate([xy, np.full((len(serving), 1), r)], axis=1)


class TBSUsersWalk:
    """The UEs working TBSs serve, walking (random waypoint) within their serving TBS's coverage.

    Their region is the intersection of their TBS cell and the disc their serving TBS covers, so a
    walk never takes one out of service; only an aftershock does. In the grid world a UE is seen on
    its nearest node, and stays on its last node where that node would be out of coverage.

    Attributes:
        users: (K,) user indices of the walkers (in the walk's row order).
    """

    def __init__(self, config: Config, scenario: Scenario, rng: np.random.Generator) -> None:
        self.config = config
        serving = scenario.serving_tbs()
        self.users = np.flatnonzero(serving >= 0).astype(np.int64)
        xy = scenario.users_xy_m[self.users]
        self.walk = RandomWaypoint(
            config.mobility, xy, cell_bounds_m(config, xy), coverage_discs(scenario, serving[self.users])
        )
        self.walk.start(rng)

    def step(
        self, scenario: Scenario, dt_s: float, cell_m: float | None, rng: np.random.Generator
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Walk ``dt_s`` seconds: the walkers whose network position changed, and those positions."""
        if not len(self.users):
            return self.users, np.zeros((0, 2))
        now = scenario.users_xy_m[self.users]
        xy = network_xy_m(self.walk.step(dt_s, rng), cell_m)
        if cell_m is not None:  # a node out of coverage: stay on the last one
            disc = self.walk.disc_m
            assert disc is not None
            dh = self.config.tbs.height_m - self.config.users.height_m
            d2 = ((xy - disc[:, :2]) ** 2).sum(axis=1) + dh * dh
            xy = np.where((d2 <= self.config.tbs.coverage_m**2)[:, None], xy, now)
        changed = (xy != now).any(axis=1)
        return self.users[changed], xy[changed]

    def remove(self, users: NDArray[np.int64]) -> NDArray[np.float64]:
        """Stop ``users`` walking here; returns their walk positions (in ``users``' order) (m)."""
        rows = np.array([int(np.flatnonzero(self.users == u)[0]) for u in users], dtype=np.int64)
        xy = self.walk.xy_m[rows].copy()
        keep = np.ones(len(self.users), dtype=bool)
        keep[rows] = False
        self.walk.keep(keep)
        self.users = self.users[keep]
        return xy

    def add(
        self,
        scenario: Scenario,
        users: NDArray[np.int64],
        xy_m: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> None:
        """``users`` (served again, at walk positions ``xy_m``, m) walk here from now on."""
        serving = scenario.serving_tbs()[users]
        self.walk.add(xy_m, cell_bounds_m(self.config, xy_m), rng, coverage_discs(scenario, serving))
        self.users = np.concatenate([self.users, users]).astype(np.int64)

    def follow_service(self, scenario: Scenario) -> None:
        """After a TBS change: every walker's disc is its serving TBS's now (a walker whose TBS
        changed ends its leg where it stands)."""
        if not len(self.users):
            return
        serving = scenario.serving_tbs()[self.users]
        disc = coverage_discs(scenario, np.maximum(serving, 0))
        assert self.walk.disc_m is not None
        moved = (disc != self.walk.disc_m).any(axis=1) & (serving >= 0)
        self.walk.disc_m[moved] = disc[moved]
        self.walk.dest_m[moved] = self.walk.xy_m[moved]


def follow_membership(deployment: Deployment, which: NDArray[np.int64] | None = None) -> Deployment:
    """Targets that left their UAV's area for another's join the nearest such area's UAV.

    ``which``: indices (into the targets) of those that moved; default all.
    """
    if deployment.association != "cluster":
        return deployment
    owner = deployment.target_owner
    which = np.arange(len(owner)) if which is None else np.asarray(which, dtype=np.int64)
    xy = deployment.targets_xy_m[which]
    d = np.hypot(*(xy[:, None, :] - deployment.area_xy_m[None, :, :]).transpose(2, 0, 1))  # (K, N)
    inside = d <= deployment.area_radius_m[None, :] * (1 + 1e-12)
    keep = inside[np.arange(len(which)), owner[which]] | ~inside.any(axis=1)
    if keep.all():
        return deployment
    nearest = np.argmin(np.where(inside, d, np.inf), axis=1)
    new_owner = owner.copy()
    new_owner[which] = np.where(keep, owner[which], nearest)
    return dataclasses.replace(
        deployment,
        target_owner=new_owner,
        target_group=new_owner.copy(),
        m_total=np.bincount(new_owner, minlength=deployment.n_uavs).astype(float),
    )


class DisasterWorld(World):
    """Walking targets and aftershocks (the engine's world hook, :mod:`uavrl.world.hook`).

    At every reset the world goes back to the episode's first state (the deployment the simulator
    was built on: every UE at its start, the TBSs as configured), the mobility model starts anew
    and the aftershocks are planned, all from the simulator's generator. Before every step the
    clock advances by ``step_s``, the targets walk, membership follows them and the due
    aftershocks fire; the step's moves and reward then see the changed world.

    Args:
        config: the configuration (its ``world``, ``mobility``, ``aftershock`` and ``energy``).
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.step_s = step_duration_s(config)
        self.horizon_steps = config.uav.battery_steps
        self.horizon_s = self.horizon_steps * self.step_s
        self.cell_m = config.uav.grid_cell_m if config.users.on_grid else None
        self.initial: Deployment | None = None
        self.time_s = 0.0
        self.steps = 0
        self.mobility: RandomWaypoint | GroupMobility | None = None
        self.events: list[AftershockEvent] = []
        self.event_rng: np.random.Generator | None = None
        """With ``aftershock.draw: layout``, the aftershocks' own generator (times and failing TBSs),
        seeded by a draw of the episode's generator, the layout's seed and the start seed; None
        otherwise (the episode's generator draws them)."""
        self.failures: list[tuple[float, int]] = []
        self.recoveries: list[tuple[float, int]] = []
        self.repairs: list[tuple[float, int]] = []
        self.tbs_walk: TBSUsersWalk | None = None

    def on_reset(self, sim: Simulator, rng: np.random.Generator) -> WorldChange | None:
        if self.initial is None:
            self.initial = sim.deployment
        change = None
        if sim.deployment is not self.initial:
            change = WorldChange(
                self.initial, users_moved=True, tbs_changed=True, targets_changed=True, areas_changed=True
            )
        self.time_s = 0.0
        self.steps = 0
        crashed = np.flatnonzero(~self.initial.scenario.tbs_working)
        self.mobility = make_mobility(self.config, self.initial.targets_xy_m, crashed, rng)
        self.event_rng = None
        if self.config.aftershock.draw == "layout":  # its own draw per layout and agent seed
            layout = self.initial.scenario.seed  # None: a scenario loaded from a file without one
            entropy = [int(rng.integers(2**63)), 0 if layout is None else int(layout) + 1]
            self.event_rng = np.random.default_rng([*entropy, int(self.config.uav.start_seed)])
        self.events = plan_events(
            self.config, rng if self.event_rng is None else self.event_rng, self.horizon_s
        )
        self.failures = []
        self.recoveries = []
        self.repairs = []
        self.tbs_walk = None
        if self.config.mobility.tbs_user_model != "static":
            self.tbs_walk = TBSUsersWalk(self.config, self.initial.scenario, rng)
        self.begin_energy(self.initial.n_uavs)
        return change

    def begin_energy(self, n_uavs: int) -> None:
        """Start an episode's energy accounting (nothing without an energy battery)."""

    def before_step(self, sim: Simulator, actions: NDArray[np.int64]) -> WorldChange | None:
        self.time_s = (self.steps + 1) * self.step_s  # the end of the step about to be taken
        self.steps += 1
        self.last_actions = actions.copy()
        dep = sim.deployment
        moved = targets = tbs = False
        walked_targets = np.empty(0, dtype=np.int64)
        same_set = True  # the same targets (walks and membership); repairs and failures change it
        if self.mobility is not None:
            before = dep.targets_xy_m  # where the network sees them now
            after = network_xy_m(self.mobility.step(self.step_s, sim.rng), self.cell_m)
            changed = np.flatnonzero((after != before).any(axis=1))
            if len(changed):
                walked_targets = changed.astype(np.int64)
                dep = with_user_positions(dep, dep.target_users[changed], after[changed])
                member = follow_membership(dep, changed)
                targets, moved, dep = member is not dep, True, member
        if self.tbs_walk is not None:
            walked, xy = self.tbs_walk.step(dep.scenario, self.step_s, self.cell_m, sim.rng)
            if len(walked):
                dep, moved = with_user_positions(dep, walked, xy), True
        while self.repairs and self.repairs[0][0] <= self.time_s + 1e-9:
            _, tbs_index = self.repairs.pop(0)
            restored, back = apply_recovery(dep, tbs_index)
            if restored is dep:
                continue
            self.recoveries.append((self.time_s, tbs_index))
            same_set = False
            leaving = np.isin(dep.target_users, back)
            xy = dep.scenario.users_xy_m[back]
            if self.mobility is not None:  # its rows are the targets', in order
                xy = self.mobility.xy_m[leaving].copy()
                self.mobility.keep(~leaving)
            dep, targets, tbs = restored, True, True
            if self.tbs_walk is not None:
                self.tbs_walk.follow_service(dep.scenario)
                if len(back):
                    self.tbs_walk.add(dep.scenario, back, xy, sim.rng)
        areas = False
        while self.events and self.events[0].time_s <= self.time_s + 1e-9:
            event = self.events.pop(0)
            tbs_index = pick_tbs(
                event, dep.scenario.tbs_working, sim.rng if self.event_rng is None else self.event_rng
            )
            if tbs_index < 0:
                continue
            failed, new_users = apply_failure(dep, tbs_index, sim.positions_m())
            if failed is dep:
                continue
            self.failures.append((self.time_s, tbs_index))
            if self.config.aftershock.repair_s > 0:
                self.repairs.append((self.time_s + self.config.aftershock.repair_s, tbs_index))
                self.repairs.sort()
            dep, targets, tbs, areas = failed, True, True, True
            same_set = False
            walk_xy = None
            if self.tbs_walk is not None:
                walk_xy = self.tbs_walk.remove(np.intersect1d(new_users, self.tbs_walk.users))
                self.tbs_walk.follow_service(dep.scenario)
            if self.mobility is not None and len(new_users):
                xy = dep.scenario.users_xy_m[new_users]
                if walk_xy is not None and len(walk_xy) == len(new_users):
                    xy = walk_xy  # where they were walking (the network saw their node)
                self.mobility.add(xy, cell_bounds_m(self.config, xy), sim.rng)
        if not (moved or targets or tbs):
            return None
        return WorldChange(
            dep,
            users_moved=moved,
            tbs_changed=tbs,
            targets_changed=targets,
            areas_changed=areas,
            moved_targets=walked_targets if moved and same_set else None,
        )


class EnergyWorld(DisasterWorld):
    """:class:`DisasterWorld` with the battery in joules (:mod:`uavrl.world.energy`).

    Every UAV has its own battery; the simulator's one battery is the fullest-drained UAV's
    energy left (J), so the episode ends (truncated) when the first UAV's energy is spent, or
    at the mission's horizon of ``uav.battery_steps`` steps, whichever comes first.
    """

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self.energy = EnergyModel.from_config(config)
        self.energy_left_j = np.zeros(0)
        self.energy_spent_j = np.zeros(0)
        self.velocity_mps = np.zeros((0, 3))  # each UAV's velocity over the last step (m/s)

    def begin_energy(self, n_uavs: int) -> None:
        self.energy_left_j = np.full(n_uavs, self.energy.battery_j)
        self.energy_spent_j = np.zeros(n_uavs)
        self.velocity_mps = np.zeros((n_uavs, 3))  # every UAV starts at rest

    @property
    def depleted(self) -> bool:
        """Some UAV's energy is spent."""
        return bool((self.energy_left_j <= 0.0).any())

    def battery_capacity(self, sim: Simulator) -> float:
        return self.energy.battery_j

    def step_cost(self, sim: Simulator) -> float:
        moved = sim.backend.moved.astype(bool)
        spent = self.energy.step_energy_j(self.last_actions, moved, self.velocity_mps)
        self.velocity_mps = self.energy.velocity_mps(self.last_actions, moved)
        before = float(self.energy_left_j.min())
        self.energy_left_j -= spent
        self.energy_spent_j += spent
        if self.steps >= self.horizon_steps:
            return before  # the mission's time is up: the rest of the battery goes with it
        return before - float(self.energy_left_j.min())


def world_for(config: Config) -> World | None:
    """The world of ``config``: None (the static world) when nothing changes during an episode."""
    if not has_dynamics(config):
        return None
    return EnergyWorld(config) if config.energy.battery_model != "steps" else DisasterWorld(config)
