"""The look-ahead reference of the dynamic tasks: the static plan, changed only where a rollout says so.

The re-planning reference (:mod:`uavrl.tasks.replan`) re-plans for the world *now* and flies there,
so it pays the travel time after every change and can end below the static plan it started from.
This reference may look at the world (it is a reference, not an agent) and keeps a *commitment*: a
target node per UAV and a way to hold it (hover, move back and forth, or fly a square circuit
through it). What a commitment scores from now to the end of the episode is measured exactly, by
playing it in a copy of the world: another simulator of the layout (:meth:`Simulator.copy`) reset
with the episode's seed and given the actions played so far, so its world (the walks and events
drawn from that seed) is the real one's, step for step:

1. at the episode start the commitment is the best, by rollout, of the static plan of the first
   state, the circle centres (``mec_hover``'s targets) and the plans searched for the world
   ``ahead`` steps later (:data:`AHEADS`: fractions of the episode left; 1 is the world of the
   last step, where ``coverage_final`` is scored), each with each hold;
2. every ``every_steps`` steps, and after a change of the target set or the TBSs (an aftershock), the
   same search from the commitment's targets gives new candidates, and the commitment is replaced
   only by one whose rollout to the end scores more; where an aftershock shares every survivor
   out among the UAVs again (``aftershock.response = recluster``) a UAV's new cluster may lie
   anywhere in its new area, so the decision at the event searches the whole areas, as the first
   does, instead of windows around the commitment;
3. the holds (for an energy battery): hovering, moving back and forth between the target and a
   neighbour (what the re-planner does where a move costs less than a hover step), or flying a
   square circuit of ``k`` nodes a side with the target as a corner, which, with the
   rotary-wing model and 5 m/s moves, costs less per step than hovering once the turns are far
   enough apart (a 90-degree turn costs the kinetic energy of the velocity change, 51 J with the
   acceleration term, against 100 J saved per step of level flight), so the battery lasts longer.

By construction the episode scores at least what the first commitment's rollout scored (a switch
is made only to a commitment whose own rollout from the same state scores more, and the real
episode is that rollout), hence at least the static plan flown and hovered (``planner_static``)
and the circle centres flown and hovered (``mec_hover``), on every layout and seed. It is still a
reference, not an optimum: the targets come from a coordinate ascent of the served count, not of
the task's metric, and the holds are a handful of fixed shapes.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uavrl.engine.episode import service_time
from uavrl.engine.simulator import Simulator
from uavrl.tasks import planner
from uavrl.world.grid import ACTION_DELTAS, BACK, FRONT, LEFT, RIGHT, step_towards

LOOKAHEAD_VERSION = 1
"""Bumped whenever the look-ahead policy changes (invalidates cached rollouts). The whole-area
search after a recluster acts only where ``aftershock.response`` is ``recluster``, which no task
measured under this version used, so their cached rollouts stand."""
AHEADS = (0.0, 0.5, 1.0)
"""Fractions of the steps left at which the searched worlds are taken (0: now, 1: the last step)."""
DITHER = -1
"""The hold ``loop`` value of moving back and forth between the target and a neighbour."""
HOLDS_WITH_ENERGY = (0, DITHER, 2, 4, 6, 8, 10, 12)
"""The holds tried where the battery is energy (0: hover; k >= 2: a k-node-a-side circuit)."""


def episode_score(sim: Simulator, metric: str) -> float:
    """The task's metric of ``sim``'s episode so far: ``coverage_final`` (the coverage after the
    last step) or ``service_time`` (:func:`uavrl.engine.episode.service_time`)."""
    st = sim.stats
    if metric == "service_time":
        return service_time(st.system_return, st.steps, sim.n_uavs, sim.config.uav.battery_steps)
    if metric == "coverage_final":
        return float(st.coverage)
    raise ValueError(f"metric={metric!r}: coverage_final or service_time")


@dataclass
class Commitment:
    """Where every UAV goes and how it holds there.

    Attributes:
        targets: (N, 3) target nodes.
        loop: the hold (0 hover, :data:`DITHER`, k >= 2 a square circuit of k nodes a side).
        circuits: per UAV, the nodes it cycles through once at its target (built on first use).
        next_index: per UAV, the circuit node it flies to next.
    """

    targets: NDArray[np.int64]
    loop: int = 0
    circuits: list[NDArray[np.int64]] = field(default_factory=list)
    next_index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def act(self, sim: Simulator) -> NDArray[np.int64]:
        """The joint action: each UAV flies to its next circuit node (one node per step, the
        ``mec_hover`` move rule), moving on to the following one when it is there."""
        if not self.circuits:
            self.circuits = [_circuit(sim, n, self.targets, self.loop) for n in range(sim.n_uavs)]
            self.next_index = np.zeros(sim.n_uavs, dtype=np.int64)
        actions = np.empty(sim.n_uavs, dtype=np.int64)
        for n, p in enumerate(sim.positions):
            c = self.circuits[n]
            if len(c) > 1 and (p == c[self.next_index[n]]).all():
                self.next_index[n] = (self.next_index[n] + 1) % len(c)
            actions[n] = step_towards(p, c[self.next_index[n]])
        return actions


def _allowed(sim: Simulator, n: int, node: NDArray[np.int64], others: NDArray[np.int64]) -> bool:
    return bool(
        sim.masks.allowed(n, int(node[0]), int(node[1])) and not (others[:, :2] == node[:2]).all(axis=1).any()
    )


def _circuit(sim: Simulator, n: int, targets: NDArray[np.int64], loop: int) -> NDArray[np.int64]:
    """UAV ``n``'s hold nodes: its target alone (hover, or no circuit fits in its area clear of the
    other targets), the target and a free neighbour (dither), or a square of ``loop`` nodes a side
    with the target as a corner (the first of the four orientations that fits)."""
    t = targets[n]
    others = np.delete(targets, n, axis=0)
    if loop == DITHER:
        for a in (FRONT, BACK, LEFT, RIGHT):
            if _allowed(sim, n, t + ACTION_DELTAS[a], others):
                return np.array([t, t + ACTION_DELTAS[a]], dtype=np.int64)
        return t[None].copy()
    if loop < 2:
        return t[None].copy()
    side = loop - 1
    for sx, sy in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        nodes = []
        for i in range(side):
            nodes.append((i * sx, 0))
        for i in range(side):
            nodes.append((side * sx, i * sy))
        for i in range(side, 0, -1):
            nodes.append((i * sx, side * sy))
        for i in range(side, 0, -1):
            nodes.append((0, i * sy))
        circuit = np.array([[t[0] + dx, t[1] + dy, t[2]] for dx, dy in nodes], dtype=np.int64)
        if all(_allowed(sim, n, c, others) for c in circuit):
            return circuit
    return t[None].copy()


@dataclass
class Decision:
    """One decision of an episode: its step, the incumbent's rollout value, the best candidate's
    and whether the commitment changed."""

    step: int
    incumbent: float
    best: float
    switched: bool
    candidates: int


class LookaheadPlanner:
    """The look-ahead reference policy (see the module docstring).

    Args:
        sim: the simulator it will play.
        initial: (N, 3) the static plan of the first state (the leaderboard's cached plan).
        metric: the task's metric, ``coverage_final`` or ``service_time``.
        every_steps: steps between decisions after the first (None: decide only at the start and
            after an aftershock).
        aheads: fractions of the steps left at which the searched worlds are taken.
        holds: the holds tried (default: hover alone, or :data:`HOLDS_WITH_ENERGY` where the
            battery is energy).
        restarts: random restarts of each search.
        seed: seeds the restarts.

    ``whole_areas_after_events`` (True where ``aftershock.response`` is ``recluster``): the decision
    at an aftershock searches the whole areas rather than windows around the commitment.
    """

    def __init__(
        self,
        sim: Simulator,
        initial: NDArray[np.int64],
        metric: str,
        every_steps: int | None = 50,
        aheads: Sequence[float] = AHEADS,
        holds: Sequence[int] | None = None,
        restarts: int = 0,
        seed: int = 0,
    ) -> None:
        if metric not in ("coverage_final", "service_time"):
            raise ValueError(f"metric={metric!r}: coverage_final or service_time")
        if every_steps is not None and every_steps < 1:
            raise ValueError(f"every_steps={every_steps}: >= 1 or None")
        if any(not 0.0 <= a <= 1.0 for a in aheads):
            raise ValueError(f"aheads={list(aheads)}: fractions in [0, 1]")
        self.metric = metric
        self.every_steps = every_steps
        self.aheads = tuple(float(a) for a in aheads)
        energy = getattr(sim.world, "energy", None) is not None and sim.world.prices_steps
        self.holds = tuple(holds) if holds is not None else (HOLDS_WITH_ENERGY if energy else (0,))
        self.restarts = int(restarts)
        self.seed = int(seed)
        self.initial = np.asarray(initial, dtype=np.int64).reshape(sim.n_uavs, 3).copy()
        self.commit = Commitment(self.initial.copy())
        self.whole_areas_after_events = sim.config.aftershock.response == "recluster"
        self._whole_areas = False
        self.decisions: list[Decision] = []
        self.plan_seconds = 0.0

    # -- the episode -------------------------------------------------------------------------
    def reset_episode(self, sim: Simulator, episode_seed: int) -> None:
        """Choose the first commitment (``sim`` was just reset with ``episode_seed``)."""
        self.rng = np.random.default_rng(self.seed)
        self._episode_seed = int(episode_seed)
        self._played: list[NDArray[np.int64]] = []
        self._twin = sim.copy()
        self.decisions = []
        self.plan_seconds = 0.0
        self._since = 0
        self._world = self._world_key(sim)
        self._first_deployment = sim.deployment
        starts = [self.initial, planner.circle_centres(sim)]
        fixed = [Commitment(s.copy(), loop) for s in starts for loop in self.holds]
        self.commit = fixed[0]
        self._decide(sim, fixed, starts, self.restarts)

    def act(self, sim: Simulator) -> NDArray[np.int64]:
        """Decide if due, then the commitment's joint action."""
        self._since += 1
        world = self._world_key(sim)
        due = self.every_steps is not None and self._since >= self.every_steps
        if (due or world != self._world) and not sim.done:
            event = world != self._world
            self._world = world
            self._since = 0
            self._whole_areas = event and self.whole_areas_after_events
            self._decide(sim, [], [self.commit.targets], 0)
            self._whole_areas = False
        actions = self.commit.act(sim)
        self._played.append(actions.copy())
        return actions

    def _world_now(self) -> Simulator:
        """The copy of the world, reset with the episode's seed and played to the real one's step."""
        twin = self._twin
        twin.reset(seed=self._episode_seed)
        for a in self._played:
            twin.step(a)
        return twin

    @staticmethod
    def _world_key(sim: Simulator) -> tuple:
        """What an aftershock changes (the target count, the TBSs' states); the areas that follow
        walking targets are not an event."""
        return (sim.n_targets, tuple(np.asarray(sim.scenario.tbs_working).tolist()))

    # -- deciding ----------------------------------------------------------------------------
    def value(self, sim: Simulator, commit: Commitment) -> float:
        """The metric ``commit`` reaches from ``sim``'s state to the end (played in copies)."""
        twin, c = self._world_now(), copy.deepcopy(commit)
        while not twin.done:
            twin.step(c.act(twin))
        return episode_score(twin, self.metric)

    def _decide(
        self, sim: Simulator, fixed: list[Commitment], starts: Sequence[NDArray[np.int64]], restarts: int
    ) -> None:
        t0 = time.perf_counter()
        incumbent = self.value(sim, self.commit)
        best, best_value = self.commit, incumbent
        candidates = [c for c in fixed if c is not self.commit]
        loops = self.holds if fixed else (self.commit.loop,)
        for targets in self._searched(sim, starts, restarts):
            candidates += [Commitment(targets.copy(), loop) for loop in loops]
        for c in candidates:
            v = self.value(sim, c)
            if v > best_value + 1e-12:
                best, best_value = c, v
        self.decisions.append(
            Decision(int(sim.stats.steps), incumbent, best_value, best is not self.commit, len(candidates))
        )
        if best is not self.commit:
            self.commit = copy.deepcopy(best)
        self.plan_seconds += time.perf_counter() - t0

    def _searched(
        self, sim: Simulator, starts: Sequence[NDArray[np.int64]], restarts: int
    ) -> list[NDArray[np.int64]]:
        """Placements found by the planner's coordinate ascent in the worlds ``aheads`` later (the
        world of a copy played on with the commitment), from each start, with ``restarts``: the
        whole areas at the first decision, the window scans around the starts after it. A world
        whose targets have neither moved nor changed since the episode's start (an energy world)
        is not searched again: its plan is the static plan."""
        first = not self.decisions or self._whole_areas
        left = int(sim.config.uav.battery_steps) - int(sim.stats.steps)
        out: list[NDArray[np.int64]] = []
        twin, c = self._world_now(), copy.deepcopy(self.commit)
        at = 0
        for ahead in sorted(self.aheads):
            goal = int(round(ahead * left))
            while at < goal and not twin.done:
                twin.step(c.act(twin))
                at += 1
            if twin.deployment is self._first_deployment:
                continue  # nothing moved: the static plan is this world's plan
            search = planner._Search(twin, None, 3, 3)
            for start in starts:
                best = search.ascend(planner.inside_areas(twin, start), local_only=not first)
                for _ in range(restarts):
                    moved = self.rng.choice(twin.n_uavs, max(1, twin.n_uavs // 3), replace=False)
                    best = search.restart(best, moved, self.rng)
                pos = best[0]
                if not any(np.array_equal(pos, o) for o in out):
                    out.append(pos)
        return out


@dataclass
class LookaheadRollout:
    """One episode of the look-ahead reference: its value, what its first decision predicted, the
    decisions, and the wall-clock (s) of planning and of the whole episode."""

    value: float
    predicted: float
    decisions: list[Decision]
    plan_seconds: float
    seconds: float


def play(policy: LookaheadPlanner, sim: Simulator, seed: int) -> LookaheadRollout:
    """One episode of ``policy`` on ``sim`` reset with ``seed``."""
    t0 = time.perf_counter()
    sim.reset(seed=seed)
    policy.reset_episode(sim, seed)
    first = policy.decisions[0].best
    while not sim.done:
        sim.step(policy.act(sim))
    return LookaheadRollout(
        value=episode_score(sim, policy.metric),
        predicted=first,
        decisions=list(policy.decisions),
        plan_seconds=policy.plan_seconds,
        seconds=time.perf_counter() - t0,
    )


__all__ = ["Commitment", "DITHER", "LookaheadPlanner", "episode_score", "play"]
