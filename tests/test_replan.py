"""The re-planning reference: re-plans as the world changes, flies legally, holds by the energy model."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.tasks import planner, replan
from uavrl.world.grid import ACTION_DELTAS, HOVER

SMALL = {"channel.rate_threshold_bps": 8000.0, "uav.battery_steps": 60}


def test_without_dynamics_the_reference_is_the_static_plan_flown_and_held(small_urban):
    sim = small_urban(SMALL)
    assert sim.world.static
    plan = planner.plan(sim, restarts=0)
    policy = replan.ReplanningPlanner(sim, initial=plan.positions)
    r = replan.rollout(policy, sim, seed=5)
    assert r.replans == 0
    # 60 steps reach every node of these areas, so the episode ends on the plan, holding it
    assert np.array_equal(sim.positions, plan.positions)
    assert r.stats.coverage == pytest.approx(plan.coverage, abs=1e-12)


def test_it_replans_at_every_aftershock_and_every_k_steps_of_walking_never_worse(small_urban):
    sim = small_urban(
        SMALL,
        **{
            "mobility.user_model": "random_waypoint",
            "users.on_grid": False,
            "world.step_duration_s": 30.0,
            "aftershock.aftershock_mode": "schedule",
            "aftershock.schedule_s": [300.0, 900.0],
            "aftershock.schedule_tbs": [1, 2],
        },
    )
    plan = planner.plan(sim, restarts=0)
    policy = replan.ReplanningPlanner(sim, initial=plan.positions, every_steps=7)
    sim.reset(seed=2)
    policy.reset_episode(sim)
    while not sim.done:
        actions = policy.act(sim)
        # every planned node is in its UAV's (current) area, on a level, and distinct
        for n, (ix, iy, iz) in enumerate(policy.targets):
            assert sim.masks.allowed(n, int(ix), int(iy)) and 0 <= iz < sim.grid.n_levels
        assert len({tuple(p) for p in policy.targets}) == sim.n_uavs
        sim.step(actions)
    failures = [int(t // 30.0) for t, _ in sim.world.failures]
    events = [step for step, event, _, _ in policy.log if event]
    assert len(failures) == 2 and policy.event_replans == 2
    # seen at the next step's action (the world changes inside the step that crosses the time)
    assert events == [f + 1 for f in failures]
    periodic = [step for step, event, _, _ in policy.log if not event]
    gaps = np.diff([0, *sorted(periodic + events)])
    assert periodic and (gaps[1:] <= 7).all() and (gaps >= 1).all()
    # a warm-started ascent never serves fewer than the old plan in the same world
    assert all(after >= before for _, _, before, after in policy.log)


def test_replan_false_never_replans_in_a_changing_world(small_urban):
    sim = small_urban(SMALL, **{"mobility.user_model": "random_waypoint", "users.on_grid": False})
    plan = planner.plan(sim, restarts=0)
    r = replan.rollout(replan.ReplanningPlanner(sim, initial=plan.positions, replan=False), sim, 1)
    assert r.replans == 0 and r.stats.steps == sim.config.uav.battery_steps


def test_auto_hold_dithers_exactly_when_a_move_costs_less_energy_than_a_hover(small_urban):
    # rotary-wing power (Zeng, Xu, Zhang 2019, Table I): P(0) = 168.5 W, P(5 m/s) = 143.6 W,
    # P(20 m/s) = 178.3 W; 20 m cells: a 4 s step moves at 5 m/s, a 1 s step at 20 m/s
    energy = {"energy.battery_model": "rotary_wing", "uav.grid_cell_m": 20.0, "uav.battery_steps": 30}
    slow = small_urban(SMALL, **energy, **{"world.step_duration_s": 4.0})
    fast = small_urban(SMALL, **energy, **{"world.step_duration_s": 1.0})
    assert replan.dither_is_cheaper(slow) and not replan.dither_is_cheaper(fast)
    assert not replan.dither_is_cheaper(small_urban(SMALL))  # a battery counted in steps


def test_dither_moves_back_and_forth_between_the_plan_and_a_neighbour(small_urban):
    sim = small_urban(SMALL)
    plan = planner.plan(sim, restarts=0)
    policy = replan.ReplanningPlanner(sim, initial=plan.positions, hold="dither")
    sim.reset(seed=0)
    sim.set_positions(plan.positions)
    policy.reset_episode(sim)
    first = policy.act(sim)
    assert (first != HOVER).all()  # every UAV leaves its planned node for its neighbour
    sim.step(first)
    second = policy.act(sim)
    for n in range(sim.n_uavs):
        assert (ACTION_DELTAS[first[n]] + ACTION_DELTAS[second[n]] == 0).all()  # and comes back
    sim.step(second)
    assert np.array_equal(sim.positions, plan.positions)


def test_an_energy_world_lasts_longer_dithering_than_hovering(small_urban):
    sim = small_urban(
        SMALL,
        **{
            "energy.battery_model": "rotary_wing",
            "uav.grid_cell_m": 20.0,
            "uav.coverage_m": 300.0,
            "world.step_duration_s": 4.0,
            "energy.battery_j": 20_000.0,
            "uav.battery_steps": 40,
        },
    )
    start = sim.fixed_start  # hold where the UAVs start: no flight before the hold
    hover = replan.rollout(replan.ReplanningPlanner(sim, initial=start, hold="hover"), sim, 0)
    dither = replan.rollout(replan.ReplanningPlanner(sim, initial=start, hold="dither"), sim, 0)
    e = sim.world.energy
    # closed form: the battery lasts ceil(B / step energy) steps
    assert hover.stats.steps == int(np.ceil(20_000.0 / e.hover_step_j))
    assert dither.stats.steps == min(40, int(np.ceil(20_000.0 / e.cruise_step_j)))
    assert dither.stats.steps > hover.stats.steps
