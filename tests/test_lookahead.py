"""The look-ahead reference: its rollouts in a copy of the world are the real episode, so it never
ends below the static plan or the circle centres; its circuits and their energy by hand."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.engine.simulator import Simulator
from uavrl.tasks import lookahead, planner, replan
from uavrl.world.grid import HOVER

SMALL = {"channel.rate_threshold_bps": 8000.0, "uav.battery_steps": 40}
WALK_AND_SHOCK = {
    "mobility.user_model": "random_waypoint",
    "users.on_grid": False,
    "world.step_duration_s": 30.0,
    "aftershock.aftershock_mode": "schedule",
    "aftershock.schedule_s": [150.0, 600.0],
    "aftershock.schedule_tbs": [1, 2],
}
ENERGY = {
    "energy.battery_model": "rotary_wing_accel",
    "uav.grid_cell_m": 20.0,
    "uav.coverage_m": 300.0,
    "world.step_duration_s": 4.0,
    "energy.battery_j": 20_000.0,
    "uav.battery_steps": 40,
}


def _played(sim: Simulator, targets: np.ndarray, seed: int, metric: str) -> float:
    """``targets`` flown and hovered (the ``planner_static`` / ``mec_hover`` rule), the metric."""
    policy = replan.ReplanningPlanner(sim, initial=targets, replan=False, hold="hover")
    replan.rollout(policy, sim, seed)
    return lookahead.episode_score(sim, metric)


@pytest.mark.parametrize("metric", ["coverage_final", "service_time"])
def test_the_episode_scores_what_its_rollouts_predicted_and_never_below_static_or_circle(small_urban, metric):
    sim = small_urban(SMALL, **WALK_AND_SHOCK)
    plan = planner.plan(sim, restarts=0).positions
    policy = lookahead.LookaheadPlanner(sim, plan, metric, every_steps=10, aheads=(0.0, 1.0), restarts=1)
    r = lookahead.play(policy, sim, seed=2)
    # the last decision's best rollout is the episode itself, and no decision lowered the value
    assert r.value == pytest.approx(r.decisions[-1].best, abs=1e-12)
    assert all(b.best >= a.best - 1e-12 for a, b in zip(r.decisions, r.decisions[1:]))
    assert all(d.best >= d.incumbent for d in r.decisions)
    assert len(r.decisions) >= 3  # the start, every 10 steps and the aftershocks
    static = _played(sim, plan, 2, metric)
    circle = _played(sim, planner.circle_centres(sim), 2, metric)
    assert r.predicted >= max(static, circle) - 1e-12
    assert r.value >= max(static, circle) - 1e-12


def test_a_copy_of_the_world_has_the_real_future(small_urban):
    """What the policy's decisions rest on: a copy of the simulator reset with the episode's seed and
    given the same actions has the same served counts at every step, and the same totals."""
    sim = small_urban(SMALL, **WALK_AND_SHOCK)
    twin = sim.copy()
    rng = np.random.default_rng(0)
    sim.reset(seed=4)
    twin.reset(seed=4)
    while not sim.done:
        a = rng.integers(0, 7, sim.n_uavs)
        assert np.array_equal(sim.step(a).served, twin.step(a).served)
    a, b = twin.stats, sim.stats
    assert twin.done and (a.steps, a.system_return, a.coverage) == (b.steps, b.system_return, b.coverage)
    assert np.array_equal(a.uav_returns, b.uav_returns)
    assert sim.stats.steps == sim.config.uav.battery_steps


def test_circuits_by_hand(small_urban):
    sim = small_urban(SMALL, **ENERGY)
    targets = planner.circle_centres(sim)
    n = 0
    for loop in (2, 4):
        c = lookahead._circuit(sim, n, targets, loop)
        assert len(c) in (1, 4 * (loop - 1))  # a square of `loop` nodes a side, or the target alone
        if len(c) > 1:
            assert np.array_equal(c[0], targets[n])  # the target is a corner
            steps = np.abs(np.diff(np.vstack([c, c[:1]]), axis=0)).sum(axis=1)
            assert (steps == 1).all()  # one node per step, round the square
            assert len({tuple(p) for p in c}) == len(c)
    d = lookahead._circuit(sim, n, targets, lookahead.DITHER)
    assert len(d) == 2 and np.abs(d[1] - d[0]).sum() == 1
    assert len(lookahead._circuit(sim, n, targets, 0)) == 1


def test_a_square_circuit_costs_what_the_turns_say_and_outlasts_hovering(small_urban):
    """With the acceleration term a 90-degree turn at v costs 1/2 m (2 v^2) = m v^2 on top of level
    flight; a square of k nodes a side turns every k - 1 steps. The battery lasts longer than
    hovering when (cruise + m v^2 / (k - 1)) < hover per step."""
    sim = small_urban(SMALL, **ENERGY)
    e = sim.world.energy
    start = sim.fixed_start
    c = lookahead.Commitment(start.copy(), loop=4)
    sim.reset(seed=0)
    c.act(sim)  # builds the circuits (the UAVs are on their targets: nothing moves yet)
    c.next_index[:] = 0
    assert all(len(k) == 12 for k in c.circuits), "the start has room for a 4-node square"
    spent = []
    while not sim.done and sim.stats.steps < 12:
        before = sim.world.energy_left_j.copy()
        sim.step(c.act(sim))
        spent.append(before - sim.world.energy_left_j)
    turn = e.mass_kg * e.move_speed_mps**2
    start_j = 0.5 * e.mass_kg * e.move_speed_mps**2
    # from rest: the first move pays 1/2 m v^2; then 3 sides of 3 moves, a turn at each corner
    assert spent[0] == pytest.approx(np.full(sim.n_uavs, e.cruise_step_j + start_j))
    for k in range(1, 12):
        extra = turn if k % 3 == 0 else 0.0
        assert spent[k] == pytest.approx(np.full(sim.n_uavs, e.cruise_step_j + extra)), k
    assert e.cruise_step_j + turn / 3 < e.hover_step_j
    assert HOVER not in c.act(sim)


@pytest.mark.parametrize("response", ["extend", "recluster"])
def test_after_a_recluster_the_search_covers_whole_areas(small_urban, monkeypatch, response):
    """Where every survivor is shared out again at an aftershock (``recluster``), a UAV's new
    cluster may lie anywhere in its new area, so the decision at the event searches whole areas;
    with ``extend`` (areas kept, targets added) it scans windows around the commitment, as every
    decision after the first does."""
    calls: list[tuple[int, bool]] = []
    ascend = planner._Search.ascend

    def spy(self, positions, *args, local_only=False, **kwargs):
        calls.append((int(step[0]), bool(local_only)))
        return ascend(self, positions, *args, local_only=local_only, **kwargs)

    step = [0]
    monkeypatch.setattr(planner._Search, "ascend", spy)
    sim = small_urban(SMALL, **WALK_AND_SHOCK, **{"aftershock.response": response})
    plan = planner.plan(sim, restarts=0).positions
    policy = lookahead.LookaheadPlanner(sim, plan, "service_time", every_steps=None, aheads=(0.5,))
    assert policy.whole_areas_after_events == (response == "recluster")
    sim.reset(seed=2)
    policy.reset_episode(sim, 2)
    while not sim.done:
        step[0] = int(sim.stats.steps)
        sim.step(policy.act(sim))
    events = sorted({s for s, _ in calls if s > 0})
    assert events == [5, 20]  # the aftershocks at 150 s and 600 s, 30 s steps
    assert all(not local for s, local in calls if s == 0)  # the first decision: whole areas
    after = [local for s, local in calls if s > 0]
    assert after and all(local == (response == "extend") for local in after)
