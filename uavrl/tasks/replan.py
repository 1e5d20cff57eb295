"""The re-planning reference: the planner (:mod:`uavrl.tasks.planner`) flown through a changing world.

On a static task the reference planner's answer is one placement. On the dynamic tasks
(docs/dynamics.md) the world changes during the episode, so the reference is a privileged
*policy*, rolled out in the same world, with the same episode seeds, as every agent is evaluated:

1. at the episode start, the static plan of the first state (the leaderboard's cached plan, or
   :func:`uavrl.tasks.planner.plan` with its restarts);
2. re-planning, with everything the simulator knows (every UE's position now, the TBS states,
   the areas): after an aftershock (a TBS's state, the target set or the areas changed), a
   coordinate ascent over the whole of each UAV's area (the planner's lattice and window scans,
   warm-started from the current plan, ``event_restarts`` random restarts); every
   ``every_steps`` steps while the users walk, a cheap local ascent: the window scans alone
   (``window`` nodes around each UAV's planned node, every level), warm-started from the plan;
3. flying: every UAV takes, each step, the action that closes its largest remaining gap to its
   planned node (the ``mec_hover`` baseline's move rule), within the action constraints (one
   node per step; leaving the area, the altitude bounds or colliding means hovering). The world
   changes before each step's moves (the simulator's world hook), so the plan is one step behind
   the world: the planner sees the state an agent's observation is taken from;
4. holding at the planned node: hovering; or, where the battery is energy and a one-node
   horizontal move costs less than a hover step (the rotary-wing model of Zeng, Xu and Zhang:
   level flight at 5 m/s draws less power than hovering, :mod:`uavrl.world.energy`), ``dither``:
   moving back and forth between the planned node and the neighbour (same level, in the area,
   free) that serves the most with the others at their planned nodes. ``hold="auto"`` (the
   default) dithers exactly when the world's energy model says it is cheaper.

With ``replan=False`` it is the static plan of the first state flown and held: what the
leaderboard reported for the dynamic tasks before, now measured in the dynamic world.

It is a reference, not an optimum: a lower bound on what a privileged controller reaches (it
does not look ahead at the walks or the aftershocks to come, and it flies to a plan rather than
planning a path). An agent may beat it (a normalised score above 1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uavrl.engine.simulator import EpisodeStats, Simulator
from uavrl.tasks import planner
from uavrl.world.grid import ACTION_DELTAS, BACK, FRONT, HOVER, LEFT, RIGHT, step_towards

REPLAN_VERSION = 1
"""Bumped whenever the re-planning policy changes (invalidates cached rollouts)."""

HOLDS = ("auto", "hover", "dither")
_OPPOSITE = {FRONT: BACK, BACK: FRONT, LEFT: RIGHT, RIGHT: LEFT}


def dither_is_cheaper(sim: Simulator) -> bool:
    """Whether the world's battery is energy and a back-and-forth hold costs less than hovering
    (never with the acceleration term at the dynamic tasks' numbers)."""
    energy = getattr(sim.world, "energy", None)
    if energy is None or not sim.world.prices_steps:
        return False
    return bool(energy.dither_step_j < energy.hover_step_j)


@dataclass
class Rollout:
    """One episode of the re-planning reference.

    Attributes:
        stats: the episode's totals (the simulator's).
        replans: re-plans made (events + periodic), the first plan not counted.
        event_replans: re-plans after an aftershock.
        plan_seconds: wall-clock spent planning during the episode (s), the first plan not counted.
        seconds: wall-clock of the whole episode, planning included (s).
        evaluations: joint placements the re-plans evaluated.
        log: per re-plan (step, after an aftershock, UEs the old plan serves in the current world,
            UEs the new plan serves).
        served_log: UEs served after each step.
    """

    stats: EpisodeStats
    replans: int = 0
    event_replans: int = 0
    plan_seconds: float = 0.0
    seconds: float = 0.0
    evaluations: int = 0
    log: list[tuple[int, bool, int, int]] = field(default_factory=list)
    served_log: list[int] = field(default_factory=list)


class ReplanningPlanner:
    """The privileged re-planning policy (see the module docstring).

    Args:
        sim: the simulator it will play (a dynamic world or a static one).
        initial: (N, 3) the static plan of the first state; None: :func:`uavrl.tasks.planner.plan`.
        replan: re-plan as the world changes; False: the first plan flown and held.
        every_steps: steps between periodic re-plans while the users walk (>= 1).
        window: half-width (nodes) of the local scans.
        event_restarts: random restarts of the re-plan after an aftershock.
        hold: ``auto``, ``hover`` or ``dither`` (see the module docstring).
        seed: seeds the restarts.
    """

    def __init__(
        self,
        sim: Simulator,
        initial: NDArray[np.int64] | None = None,
        replan: bool = True,
        every_steps: int = 10,
        window: int = 3,
        event_restarts: int = 0,
        hold: str = "auto",
        seed: int = 0,
    ) -> None:
        if hold not in HOLDS:
            raise ValueError(f"hold={hold!r}: one of {HOLDS}")
        if every_steps < 1:
            raise ValueError(f"every_steps={every_steps}: >= 1")
        self.replan = replan
        self.every_steps = int(every_steps)
        self.window = int(window)
        self.event_restarts = int(event_restarts)
        self.hold = hold
        self.rng = np.random.default_rng(seed)
        if initial is None:
            initial = planner.plan(sim, seed=seed).positions
        self.initial = np.asarray(initial, dtype=np.int64).reshape(sim.n_uavs, 3).copy()
        self.targets = self.initial.copy()
        self.dither = np.full(sim.n_uavs, HOVER, dtype=np.int64)
        self._dither_of: NDArray[np.int64] | None = None
        self.replans = self.event_replans = self.evaluations = 0
        self.plan_seconds = 0.0
        self.log: list[tuple[int, bool, int, int]] = []

    # -- the episode -------------------------------------------------------------------------
    def reset_episode(self, sim: Simulator) -> None:
        """Back to the first plan (the simulator was just reset to the first state)."""
        self.targets = self.initial.copy()
        self._dither_of = None
        self._seen = sim.deployment
        self._tbs = sim.scenario.tbs_working.copy()
        self._targets_seen = sim.n_targets
        self._areas = sim.deployment.area_radius_m.copy()
        self._since = 0
        self._step = 0
        self.replans = self.event_replans = self.evaluations = 0
        self.plan_seconds = 0.0
        self.log = []

    def act(self, sim: Simulator) -> NDArray[np.int64]:
        """The joint action now: re-plan if due, then fly towards the plan (or hold)."""
        self._since += 1
        self._step += 1
        if self.replan and sim.deployment is not self._seen:
            event = (
                sim.n_targets != self._targets_seen
                or not np.array_equal(sim.scenario.tbs_working, self._tbs)
                or not np.array_equal(sim.deployment.area_radius_m, self._areas)
            )
            if event or self._since >= self.every_steps:
                self._replan(sim, event)
        dither = self._hold_dither(sim)
        if dither and self._dither_of is None:
            self._choose_dither(sim)
        actions = np.empty(sim.n_uavs, dtype=np.int64)
        for n, (p, t) in enumerate(zip(sim.positions, self.targets)):
            a = step_towards(p, t)
            if dither and self.dither[n] != HOVER:
                partner = t + ACTION_DELTAS[self.dither[n]]
                if a == HOVER:
                    a = int(self.dither[n])
                elif (p == partner).all():
                    a = _OPPOSITE[int(self.dither[n])]
            actions[n] = a
        return actions

    def _hold_dither(self, sim: Simulator) -> bool:
        return self.hold == "dither" or (self.hold == "auto" and dither_is_cheaper(sim))

    # -- planning ----------------------------------------------------------------------------
    def _replan(self, sim: Simulator, event: bool) -> None:
        t0 = time.perf_counter()
        search = planner._Search(sim, None, 3, self.window)
        start = self._inside(sim, self.targets)
        start_s, _ = search.evaluate(start)
        best = search.ascend(start, local_only=not event)
        if event:
            for r in range(self.event_restarts):
                moved = range(sim.n_uavs) if r % 2 else self.rng.choice(sim.n_uavs, max(1, sim.n_uavs // 3))
                best = search.restart(best, moved, self.rng)
        pos, best_s, _ = best
        self.log.append((self._step, event, int(start_s), int(best_s)))
        self.targets = pos
        self._dither_of = None
        self.evaluations += search.evaluations
        self.plan_seconds += time.perf_counter() - t0
        self.replans += 1
        self.event_replans += int(event)
        self._seen = sim.deployment
        self._tbs = sim.scenario.tbs_working.copy()
        self._targets_seen = sim.n_targets
        self._areas = sim.deployment.area_radius_m.copy()
        self._since = 0

    _inside = staticmethod(planner.inside_areas)

    def _choose_dither(self, sim: Simulator) -> None:
        """Each UAV's dither move: the free horizontal neighbour serving the most (others planned)."""
        self.dither[:] = HOVER
        for n in range(sim.n_uavs):
            best = -1
            for a in (FRONT, BACK, LEFT, RIGHT):
                node = self.targets[n] + ACTION_DELTAS[a]
                if not sim.masks.allowed(n, int(node[0]), int(node[1])):
                    continue
                if (np.delete(self.targets, n, axis=0) == node).all(axis=1).any():
                    continue
                trial = self.targets.copy()
                trial[n] = node
                served = int(sim.evaluate_at(trial).sum())
                if served > best:
                    best, self.dither[n] = served, a
        self._dither_of = self.targets.copy()


def rollout(policy: ReplanningPlanner, sim: Simulator, seed: int) -> Rollout:
    """Play one episode of ``policy`` on ``sim`` (reset with ``seed``); its totals and costs."""
    t0 = time.perf_counter()
    sim.reset(seed=seed)
    policy.reset_episode(sim)
    served = []
    while not sim.done:
        served.append(int(sim.step(policy.act(sim)).served.sum()))
    return Rollout(
        stats=sim.stats,
        replans=policy.replans,
        event_replans=policy.event_replans,
        plan_seconds=policy.plan_seconds,
        seconds=time.perf_counter() - t0,
        evaluations=policy.evaluations,
        log=list(policy.log),
        served_log=served,
    )
