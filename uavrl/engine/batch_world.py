"""Where the world changes inside the batch: walking users and the energy battery, compiled per copy.

A copy of :class:`uavrl.engine.batched.BatchedSimulator` whose world is a
:class:`~uavrl.world.dynamics.DisasterWorld` or :class:`~uavrl.world.dynamics.EnergyWorld` (targets
walking by random waypoint or in groups, users on grid nodes; aftershocks and repairs; an energy
battery) has that world stepped here, inside the compiled batched step, instead of by the world's
Python hooks:
the same expressions in the same order, on the same arrays, so the copy steps bit for bit as a
lone simulator (tests/test_batched.py holds them equal step for step). Per step and copy, before
the UAVs move (the world's ``before_step``):

- the walkers advance ``step_s`` seconds (:meth:`uavrl.world.mobility.RandomWaypoint.step` or
  :meth:`uavrl.world.mobility.GroupMobility.step`, their arrays updated in place, their draws
  taken from the copy's own generator in numpy's order);
- the network sees each target on its nearest node (:func:`uavrl.world.mobility.network_xy_m`);
  a target that changed node gets its node, its position and the TBSs' interference there (a
  table of the working TBSs' summed power at every node, built once per layout with the
  reference formula, :func:`uavrl.radio.links.tbs_power_w`), in the copy's own model arrays
  (:meth:`uavrl.engine.fast.FastBackend.own_targets`);
- membership follows (:func:`uavrl.world.dynamics.follow_membership`): a target that left its
  UAV's area for another's joins the nearest such area's UAV, and M_total_n is counted again;

and after the step (the world's ``step_cost``) each UAV pays its move in joules
(:class:`uavrl.world.energy.EnergyModel`), the episode's battery the drop of the lowest UAV's.

An event (an aftershock, a repair) is the world's Python hook's: at the step it falls due the
batch calls that copy's ``before_step`` (the step's walk included, in the same draw order) and
takes its changed deployment, model and arrays. A world with TBS-served UEs walking, or users off
the grid, keeps its Python hooks at every step. The Python
deployment of a walking copy is brought up to date when something reads it
(:func:`deployment_now`), and at its reset, where the world goes back to its first state.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine.fast import FastBackend
from uavrl.engine.simulator import Simulator
from uavrl.radio.links import tbs_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.dynamics import DisasterWorld, EnergyWorld
from uavrl.world.grid import ACTION_DELTAS
from uavrl.world.mobility import GroupMobility, RandomWaypoint

WALK = 1
"""Mode bit: the copy's targets walk (random waypoint) in the compiled step."""
ENERGY = 2
"""Mode bit: the copy's steps are priced in joules in the compiled step."""
EVENTS = 4
"""Mode bit: the world has events (aftershocks, repairs) that its Python hook fires, at the steps
they fall due (:func:`events_due`); every other step's change is compiled."""
GROUP = 8
"""Mode bit: the targets walk in groups (reference point group mobility) rather than alone."""
ACCEL = 16
"""Mode bit: every change of a UAV's velocity costs its kinetic energy (``rotary_wing_accel``:
:meth:`uavrl.world.energy.EnergyModel.step_energy_j`)."""

# the scalars of a compiled world (``params``, float64)
P_STEP_S = 0  # seconds per step
P_SPEED_MIN = 1  # walking speeds (m/s)
P_SPEED_MAX = 2
P_PAUSE_MAX = 3  # longest pause at a waypoint (s)
P_CELL_M = 4  # grid cell (m): the network sees a walker on its nearest node
P_HOVER_J = 5  # energy of a step hovering (J)
P_HORIZON = 6  # the mission's steps: its last one spends what is left
P_GROUP_RADIUS = 7  # largest member offset change from its start (m)
P_HALF_MASS = 8  # m / 2 (kg): a velocity change dv costs m / 2 |dv|^2 (J)
N_PARAMS = 9


def compiled_mode(sim: Simulator) -> int:
    """The mode bits of the world of ``sim`` that the compiled step can take over (0: none, its
    Python hooks run; any other world than walking targets and an energy battery keeps them)."""
    world = sim.world
    if type(world) not in (DisasterWorld, EnergyWorld) or type(sim.backend) is not FastBackend:
        return 0
    cfg = sim.config
    if cfg.mobility.tbs_user_model != "static":
        return 0
    mode = ENERGY if type(world) is EnergyWorld else 0
    if mode and world.energy.acceleration:
        mode |= ACCEL
    if cfg.aftershock.aftershock_mode != "none":
        mode |= EVENTS
    if cfg.mobility.user_model == "static":
        return mode
    table = sim.backend.model.power_table
    g = sim.grid
    covers = table.shape[0] == g.n_levels and table.shape[1] >= g.nx and table.shape[2] >= g.ny
    on_grid = world.cell_m is not None and sim.backend.uses_power_table
    if not (on_grid and covers):
        return 0
    return mode | WALK | (GROUP if cfg.mobility.user_model == "group" else 0)


def next_event_s(sim: Simulator) -> float:
    """When the world of ``sim`` fires its next event (an aftershock, a repair) (s; inf: none).

    Its ``before_step`` fires those due by the end of the step about to be taken: after ``k``
    steps, those at or before ``(k + 1) step_s`` (:func:`events_due`)."""
    world = sim.world
    t = np.inf
    if world.events:
        t = min(t, world.events[0].time_s)
    if world.repairs:
        t = min(t, world.repairs[0][0])
    return float(t)


def events_due(next_s: NDArray[np.float64], steps: NDArray[np.int64], step_s: NDArray[np.float64]):
    """Which copies' next event falls due at their next step (the test of ``before_step``)."""
    return next_s <= (steps + 1) * step_s + 1e-9


def tbs_node_table(deployment: Deployment, nx: int, ny: int, cell_m: float) -> NDArray[np.float64]:
    """(nx, ny) the working TBSs' summed power (W) at a UE on every grid node (ix cell, iy cell),
    by the reference formula, summed over the TBSs in their order as the fast backend sums it."""
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    xy = np.stack([ix.ravel() * cell_m, iy.ravel() * cell_m], axis=1).astype(np.float64)
    sc = deployment.scenario
    only = dataclasses.replace(sc, users_xy_m=xy)
    power = tbs_power_w(only)  # (J, nx ny)
    return np.ascontiguousarray(power.sum(axis=0).reshape(nx, ny))


_TBS_TABLES_KEPT = 32  # TBS node tables kept per layout (its first deployment's memo)


def shared_tbs_table(sim: Simulator) -> NDArray[np.float64]:
    """:func:`tbs_node_table` of the layout ``sim`` starts from with the TBSs that work now (copies
    of a layout, and the same aftershocks in other episodes, share one). Kept in the memo of the
    layout's first deployment (the world's own object), not in a module global."""
    first = sim._first_areas[0]
    kept = first.memo.setdefault("tbs_tables", {})
    key = (id(first.scenario), sim.deployment.scenario.tbs_working.tobytes())
    hit = kept.get(key)
    if hit is not None and hit[0] is first.scenario:
        return hit[1]
    table = tbs_node_table(sim.deployment, sim.grid.nx + 1, sim.grid.ny + 1, sim.grid.cell_m)
    kept[key] = (first.scenario, table)
    while len(kept) > _TBS_TABLES_KEPT:
        kept.pop(next(iter(kept)))
    return table


_EMPTY2 = np.zeros((0, 2))
_EMPTY1 = np.zeros(0)
_NO_VELOCITY = (np.zeros((0, 3)), np.zeros((7, 3)))  # the UAVs' velocities, each action's
_NO_GROUP = (
    np.zeros(0, dtype=np.int64),  # group of each member
    _EMPTY2,  # shelters
    np.zeros(0, dtype=np.bool_),  # team
    _EMPTY2,  # reference points
    np.zeros(0, dtype=np.int64),  # goal
    _EMPTY1,  # group speed
    _EMPTY1,  # group pause
    _EMPTY2,  # offset
    _EMPTY2,  # offset0
)
# the flags of a compiled world (``flags``, int64)
F_MODE = 0  # the mode bits
F_CLUSTER = 1  # membership follows the areas (cluster association)
F_STEPS = 2  # steps taken (the world's clock)
F_CHANGED = 3  # the episode step of the world's last change
F_SKIP = 4  # 1: this step's change was made by the Python hook (an event was due)
N_FLAGS = 5


def static_arrays(sim: Simulator) -> tuple:
    """The kernel's world tuple of a copy whose world the compiled step leaves alone (mode 0)."""
    flags = np.zeros(N_FLAGS, dtype=np.int64)
    walk = (_EMPTY2, _EMPTY2, _EMPTY1, _EMPTY1, np.zeros((0, 4)))
    targets = (_EMPTY2, np.zeros((0, 2), dtype=np.int64), _EMPTY1, np.zeros(0, dtype=np.int64))
    statics = (_EMPTY1, np.zeros((0, 3)), np.zeros((1, 1)))  # M_total_n, areas, TBS node table
    energy = (_EMPTY1, _EMPTY1, np.zeros(7))
    return own_views(
        (flags, np.zeros(N_PARAMS), *walk, *targets, *statics, *energy, sim.rng, *_NO_GROUP, *_NO_VELOCITY)
    )


def world_arrays(sim: Simulator, mode: int) -> tuple:
    """The compiled world of copy ``sim`` in the kernel's form (its arrays are the world's and the
    backend's own, updated in place): (mode, params, walkers (xy, dest, speed, pause, bounds),
    the model's per-target arrays (xy, ij, TBS interference, owner), M_total_n, areas (N, 3),
    the TBS node table, energy (left, spent, per action), generator, then the group mobility's
    arrays (group, shelters, team, reference points, goals, speeds, pauses, offsets, first
    offsets), then the UAVs' velocities (N, 3) m/s and each action's velocity when it moves
    (7, 3) m/s); the flags are ``F_*``."""
    world = sim.world
    params = np.zeros(N_PARAMS)
    params[P_STEP_S] = world.step_s
    params[P_HORIZON] = world.horizon_steps
    walk: tuple = (_EMPTY2, _EMPTY2, _EMPTY1, _EMPTY1, np.zeros((0, 4)))
    group: tuple = _NO_GROUP
    table = np.zeros((1, 1))
    if mode & WALK:
        mob = world.mobility
        if isinstance(mob, RandomWaypoint):
            walk = (mob.xy_m, mob.dest_m, mob.speed_mps, mob.pause_s, mob.bounds_m)
        elif isinstance(mob, GroupMobility):
            walk = (mob.xy_m, _EMPTY2, _EMPTY1, _EMPTY1, mob.bounds_m)
            group = (
                mob.group,
                mob.shelters_m,
                mob.team,
                mob.ref_m,
                mob.goal,
                mob.speed_mps,
                mob.pause_s,
                mob.offset_m,
                mob.offset0_m,
            )
        cfg = sim.config.mobility
        params[P_SPEED_MIN], params[P_SPEED_MAX] = cfg.speed_min_mps, cfg.speed_max_mps
        params[P_PAUSE_MAX] = cfg.pause_max_s
        params[P_GROUP_RADIUS] = cfg.group_radius_m
        params[P_CELL_M] = world.cell_m
        table = shared_tbs_table(sim)
    energy: tuple = (_EMPTY1, _EMPTY1, np.zeros(7))
    velocity: tuple = _NO_VELOCITY
    if mode & ENERGY:
        energy = (world.energy_left_j, world.energy_spent_j, world.energy.action_energy_j())
        params[P_HOVER_J] = world.energy.hover_step_j
    if mode & ACCEL:  # the world's own velocity array, updated in place (EnergyWorld.step_cost's)
        world.velocity_mps = np.ascontiguousarray(world.velocity_mps, dtype=np.float64)
        velocity = (world.velocity_mps, ACTION_DELTAS * world.energy.move_speed_mps)
        params[P_HALF_MASS] = 0.5 * world.energy.mass_kg
    model = sim.backend.model
    dep = sim.deployment
    areas = np.concatenate([dep.area_xy_m, dep.area_radius_m[:, None]], axis=1)
    cluster = 1 if dep.association == "cluster" else 0
    flags = np.array([mode, cluster, world.steps, sim.world_changed_step, 0], dtype=np.int64)
    targets = (model.targets_xy, model.targets_ij, model.tbs_interference_w, model.target_owner)
    return own_views(
        (flags, params, *walk, *targets, model.m_total, areas, table, *energy, sim.rng, *group, *velocity)
    )


def own_views(world: tuple) -> tuple:
    """``world`` with every array a view of its own (the same memory, a reference count of its
    own): the kernel takes a reference to each, and arrays shared by copies (the TBS table, the
    empty ones) would have the threads update one count together."""
    return tuple(a.view() if isinstance(a, np.ndarray) else a for a in world)


def deployment_now(
    sim: Simulator, model_xy: NDArray[np.float64], owner: NDArray[np.int64], m_total: NDArray[np.float64]
) -> Deployment:
    """The deployment of a walking copy as the Python hooks would have left it: the targets at
    their network positions ``model_xy``, their owners and M_total_n."""
    dep = sim.deployment
    sc = dep.scenario
    xy = sc.users_xy_m.copy()
    xy[dep.target_users] = model_xy
    return dataclasses.replace(
        dep,
        scenario=dataclasses.replace(sc, users_xy_m=xy),
        target_owner=owner.copy(),
        target_group=owner.copy(),
        m_total=m_total.copy(),
    )


@numba.njit(cache=True, nogil=True)
def before_step(world, steps):
    """The world's change before the UAVs move (walking targets; the clock) at episode step
    ``steps`` (the steps taken so far): the step of the last change is kept as the simulator's
    ``world_changed_step``."""
    flags = world[0]
    if flags[F_SKIP]:  # the Python hook made this step's change (and advanced the clock)
        flags[F_SKIP] = 0
        return
    flags[F_STEPS] += 1
    if flags[F_MODE] & WALK and world[2].shape[0] > 0:
        if flags[F_MODE] & GROUP:
            walk_groups(world)
        else:
            walk_waypoints(world)
        if network_positions(world):
            flags[F_CHANGED] = steps


@numba.njit(cache=True, nogil=True)
def walk_waypoints(world):
    """:meth:`uavrl.world.mobility.RandomWaypoint.step` of the targets, in place."""
    params, xy, dest, speed, pause, bounds = world[1:7]
    rng = world[17]
    dt = params[P_STEP_S]
    m = xy.shape[0]
    arrived = np.zeros(m, dtype=np.bool_)
    left_m = np.zeros(m)
    for i in range(m):
        pausing = min(pause[i], dt)
        pause[i] -= pausing
        dist = speed[i] * (dt - pausing)
        gx = dest[i, 0] - xy[i, 0]
        gy = dest[i, 1] - xy[i, 1]
        length = math.hypot(gx, gy)
        if length <= dist:
            arrived[i] = True
            xy[i, 0] = dest[i, 0]
            xy[i, 1] = dest[i, 1]
            left_m[i] = dist - length
        else:
            frac = dist / max(length, 1e-300)
            xy[i, 0] = xy[i, 0] + gx * frac
            xy[i, 1] = xy[i, 1] + gy * frac
    # the arrived walkers' next legs, drawn as numpy draws them: pauses, waypoints, speeds
    for i in range(m):
        if arrived[i]:
            left_s = left_m[i] / speed[i]
            pause[i] = max(rng.uniform(0.0, params[P_PAUSE_MAX]) - left_s, 0.0)
    for i in range(m):
        if arrived[i]:
            u0 = rng.random()
            u1 = rng.random()
            dest[i, 0] = bounds[i, 0] + u0 * (bounds[i, 2] - bounds[i, 0])
            dest[i, 1] = bounds[i, 1] + u1 * (bounds[i, 3] - bounds[i, 1])
    for i in range(m):
        if arrived[i]:
            speed[i] = rng.uniform(params[P_SPEED_MIN], params[P_SPEED_MAX])


@numba.njit(cache=True, nogil=True)
def walk_groups(world):
    """:meth:`uavrl.world.mobility.GroupMobility.step` of the targets, in place."""
    params, xy, bounds = world[1], world[2], world[6]
    rng = world[17]
    group, shelters, team, ref, goal, gspeed, gpause, offset, offset0 = world[18:27]
    dt = params[P_STEP_S]
    g = ref.shape[0]
    relaunch = np.zeros(g, dtype=np.bool_)
    for j in range(g):  # the reference points walk to their shelters (_walk)
        pausing = min(gpause[j], dt)
        gpause[j] -= pausing
        dist = gspeed[j] * (dt - pausing)
        dx = shelters[goal[j], 0]
        dy = shelters[goal[j], 1]
        gx = dx - ref[j, 0]
        gy = dy - ref[j, 1]
        length = math.hypot(gx, gy)
        if length <= dist:
            ref[j, 0] = dx
            ref[j, 1] = dy
            relaunch[j] = team[j]
        else:
            frac = dist / max(length, 1e-300)
            ref[j, 0] = ref[j, 0] + gx * frac
            ref[j, 1] = ref[j, 1] + gy * frac
    for j in range(g):  # teams pause, then head for another shelter
        if relaunch[j]:
            gpause[j] = rng.uniform(0.0, params[P_PAUSE_MAX])
    for j in range(g):
        if relaunch[j]:
            goal[j] = rng.integers(0, shelters.shape[0])
    m = xy.shape[0]
    phi = np.empty(m)
    for i in range(m):
        phi[i] = rng.uniform(0.0, 2.0 * np.pi)
    step_r = params[P_SPEED_MIN] * dt
    limit = params[P_GROUP_RADIUS]
    cap = params[P_SPEED_MAX] * dt
    for i in range(m):
        r = step_r * rng.random()
        ox = offset[i, 0] + r * math.cos(phi[i])
        oy = offset[i, 1] + r * math.sin(phi[i])
        drx = ox - offset0[i, 0]
        dry = oy - offset0[i, 1]
        # hypot <= |x| + |y|: well inside the limit, the norm is not needed (nor its value)
        if abs(drx) + abs(dry) > limit * (1.0 - 1e-12):
            norm = math.hypot(drx, dry)
            if norm > limit:
                f = limit / max(norm, 1e-300)
                ox = offset0[i, 0] + drx * f
                oy = offset0[i, 1] + dry * f
        k = group[i]
        tx = min(max(ref[k, 0] + ox, bounds[i, 0]), bounds[i, 2])
        ty = min(max(ref[k, 1] + oy, bounds[i, 1]), bounds[i, 3])
        mx = tx - xy[i, 0]
        my = ty - xy[i, 1]
        scale = 1.0
        if abs(mx) + abs(my) > cap * (1.0 - 1e-12):  # else the length is within the cap
            length = math.hypot(mx, my)
            if length > cap:
                scale = cap / max(length, 1e-300)
        xy[i, 0] = xy[i, 0] + mx * scale
        xy[i, 1] = xy[i, 1] + my * scale
        offset[i, 0] = xy[i, 0] - ref[k, 0]
        offset[i, 1] = xy[i, 1] - ref[k, 1]


@numba.njit(cache=True, nogil=True)
def network_positions(world):
    """Where the network sees the walked targets (their nearest nodes), their TBS interference
    and owners; whether a target changed node (the world changed)."""
    flags, params, xy = world[0], world[1], world[2]
    txy, tij, tbs_if, owner, m_total, areas, table = world[7:14]
    m = xy.shape[0]
    cell = params[P_CELL_M]
    moved_owner = False
    changed = False
    n_uav = m_total.shape[0]
    near = 0.5 * cell * (1.0 - 1e-9)  # within it of its node, a walker's nearest node is the same
    for t in range(m):  # the walkers are the targets, in order
        if abs(xy[t, 0] - txy[t, 0]) < near and abs(xy[t, 1] - txy[t, 1]) < near:
            continue  # (x / cell is then within half a cell of the node's index: the same rint)
        ax = np.rint(xy[t, 0] / cell) * cell
        ay = np.rint(xy[t, 1] / cell) * cell
        if ax == txy[t, 0] and ay == txy[t, 1]:
            continue
        changed = True
        txy[t, 0] = ax
        txy[t, 1] = ay
        ix = np.int64(np.rint(ax / cell))
        iy = np.int64(np.rint(ay / cell))
        tij[t, 0] = ix
        tij[t, 1] = iy
        tbs_if[t] = table[ix, iy]
        if flags[F_CLUSTER] and follow(t, ax, ay, owner, areas, n_uav):
            moved_owner = True
    if moved_owner:
        for n in range(n_uav):
            m_total[n] = 0.0
        for t in range(owner.shape[0]):
            m_total[owner[t]] += 1.0
    return changed


@numba.njit(cache=True, nogil=True)
def follow(t, x, y, owner, areas, n_uav):
    """:func:`follow_membership` of target t at (x, y): whether it changed UAV."""
    o = owner[t]
    best = np.inf
    nearest = -1
    keep = False
    for n in range(n_uav):
        d = math.hypot(x - areas[n, 0], y - areas[n, 1])
        if d <= areas[n, 2] * (1 + 1e-12):
            if n == o:
                keep = True
            if d < best:
                best = d
                nearest = n
    if keep or nearest < 0:
        return False
    owner[t] = nearest
    return True


@numba.njit(cache=True, nogil=True)
def step_cost(world, actions, moved):
    """:meth:`EnergyWorld.step_cost`: every UAV's energy of its move (J), the battery's drop; with
    ``ACCEL`` plus m / 2 |v - v_before|^2 of its change of velocity (its velocity kept for the next)."""
    flags, params = world[0], world[1]
    left, spent, per_action = world[14], world[15], world[16]
    velocity, action_velocity = world[27], world[28]
    accel = flags[F_MODE] & ACCEL
    before = np.inf
    for n in range(left.shape[0]):
        before = min(before, left[n])
    after = np.inf
    for n in range(left.shape[0]):
        e = per_action[actions[n]] if moved[n] else params[P_HOVER_J]
        if accel:  # at most two components of dv are nonzero, so any order sums them alike
            dv2 = 0.0
            for j in range(3):
                v = action_velocity[actions[n], j] if moved[n] else 0.0
                d = v - velocity[n, j]
                dv2 += d * d
                velocity[n, j] = v
            e = e + params[P_HALF_MASS] * dv2
        left[n] -= e
        spent[n] += e
        after = min(after, left[n])
    if flags[F_STEPS] >= params[P_HORIZON]:
        return before  # the mission's time is up: the rest of the battery goes with it
    return before - after
