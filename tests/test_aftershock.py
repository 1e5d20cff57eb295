"""Aftershocks: what a TBS failure does to the targets, the areas and M_total_n."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.core.config import Config
from uavrl.engine.reference import evaluate_network
from uavrl.engine.simulator import Simulator
from uavrl.world.aftershock import AftershockEvent, apply_failure, pick_tbs, plan_events


@pytest.fixture(scope="module")
def sims():
    return {
        r: Simulator(Config().with_overrides(response=r), backend="reference")
        for r in ("extend", "recluster")
    }


def test_a_failure_makes_exactly_its_tbs_served_users_unserved(sims):
    sim = sims["extend"]
    sim.reset(seed=0)
    xyz = sim.positions_m()
    before = evaluate_network(sim.deployment, xyz)
    for tbs in (1, 2):  # the paper's two working TBSs
        dep, new = apply_failure(sim.deployment, tbs, xyz)
        after = evaluate_network(dep, xyz)
        its_users = np.flatnonzero(before.served & (before.serving == sim.n_uavs + tbs))
        lost = np.flatnonzero(before.served & ~after.served)
        picked_up = its_users[after.served[its_users]]  # a UAV already in range serves them
        assert len(its_users) > 0 and len(lost) > 0
        assert np.array_equal(lost, np.setdiff1d(its_users, picked_up))
        assert (after.serving[picked_up] < sim.n_uavs).all()
        assert not (after.serving == sim.n_uavs + tbs).any()
        assert np.array_equal(np.sort(new), np.flatnonzero(before.serving == sim.n_uavs + tbs))
        assert not dep.scenario.tbs_working[tbs] and dep.scenario.config.tbs.states[tbs] == 0


def test_extend_keeps_areas_and_adds_targets_to_m_total(sims):
    sim = sims["extend"]
    sim.reset(seed=0)
    dep0 = sim.deployment
    dep, new = apply_failure(dep0, 1, sim.positions_m())
    assert dep.m_total.sum() == dep0.m_total.sum() + len(new)
    assert np.array_equal(dep.target_users[: dep0.n_targets], dep0.target_users)
    grew = dep.m_total > dep0.m_total
    assert grew.any() and np.array_equal(dep.m_total[~grew], dep0.m_total[~grew])
    # every old area lies inside the new one (so no UAV is stranded), and holds its new targets
    gap = np.hypot(*(dep.area_xy_m - dep0.area_xy_m).T)
    assert (gap + dep0.area_radius_m <= dep.area_radius_m * (1 + 1e-9) + 1e-6).all()
    xy = dep.targets_xy_m
    d = np.hypot(*(xy - dep.area_xy_m[dep.target_owner]).T)
    assert (d <= dep.area_radius_m[dep.target_owner] + 1e-6).all()
    # a second failure of the same TBS changes nothing
    again, none = apply_failure(dep, 1, sim.positions_m())
    assert again is dep and len(none) == 0


def test_recluster_keeps_the_fleet_and_puts_every_uav_in_its_new_area(sims):
    sim = sims["recluster"]
    sim.reset(seed=0)
    dep0 = sim.deployment
    xyz = sim.positions_m()
    dep, new = apply_failure(dep0, 2, xyz)
    assert dep.n_uavs == dep0.n_uavs
    assert dep.m_total.sum() == dep0.m_total.sum() + len(new)
    assert (dep.m_total > 0).all()
    d = np.hypot(*(xyz[:, :2] - dep.area_xy_m).T)
    assert (d <= dep.area_radius_m + 1e-6).all()


def test_poisson_events_arrive_at_the_configured_rate():
    cfg = Config().with_overrides(aftershock_mode="poisson", rate_per_s=0.02)
    rng = np.random.default_rng(0)
    counts = [len(plan_events(cfg, rng, 300.0)) for _ in range(2000)]
    # Poisson(0.02 * 300 = 6): mean 6 within 4 standard errors (sd 6^0.5 / 2000^0.5 = 0.055)
    assert np.mean(counts) == pytest.approx(6.0, abs=0.22)
    assert np.var(counts) == pytest.approx(6.0, rel=0.15)


def test_a_schedule_is_sorted_cut_at_the_horizon_and_random_events_pick_working_tbss():
    cfg = Config().with_overrides(
        {
            "aftershock.aftershock_mode": "schedule",
            "aftershock.schedule_s": [50, 10, 400],
            "aftershock.schedule_tbs": [2, 1, 1],
        }
    )
    events = plan_events(cfg, np.random.default_rng(0), 300.0)
    assert events == [AftershockEvent(10.0, 1), AftershockEvent(50.0, 2)]
    rng = np.random.default_rng(0)
    working = np.array([False, True, False, True])
    picks = {pick_tbs(AftershockEvent(1.0, -1), working, rng) for _ in range(50)}
    assert picks == {1, 3}
    assert pick_tbs(AftershockEvent(1.0, -1), np.zeros(4, bool), rng) == -1


def test_recluster_matches_uavs_to_clusters_by_the_least_total_distance(sims):
    """The assignment against brute force: over every permutation of UAVs to the new clusters, the
    one the failure chose has the least summed distance from each UAV to its cluster's enclosing
    circle centre (the clusters read back from the new owners)."""
    import itertools

    from uavrl.world.clustering import minimal_enclosing_circle

    sim = sims["recluster"]
    sim.reset(seed=0)
    xyz = sim.positions_m()
    dep, _ = apply_failure(sim.deployment, 1, xyz)
    xy = dep.scenario.users_xy_m[dep.target_users]
    n = dep.n_uavs
    centres = np.array([minimal_enclosing_circle(xy[dep.target_owner == u])[:2] for u in range(n)])
    cost = np.hypot(*(xyz[:, None, :2] - centres[None, :, :]).transpose(2, 0, 1))  # UAV x cluster
    chosen = float(np.trace(cost))  # UAV u owns the cluster whose owner is u
    perms = np.array(list(itertools.permutations(range(n))))
    best = float(cost[np.arange(n)[None, :], perms].sum(axis=1).min())
    assert n >= 6 and chosen <= best + 1e-9


def test_the_worlds_kept_failures_and_tbs_tables_change_no_step(monkeypatch):
    """The failed deployments and TBS node tables a world keeps (in its deployment's memo, shared
    by a batch's copies and episodes) are what it would build afresh: a batch of aftershock-v2
    copies steps bit for bit the same with nothing kept, over both failures (steps 15 and 60)."""
    from uavrl.engine import batch_world
    from uavrl.engine.batched import BatchedSimulator
    from uavrl.tasks.registry import make_simulator
    from uavrl.world import aftershock

    def play() -> tuple[list[np.ndarray], dict]:
        batch = BatchedSimulator.for_training(make_simulator("aftershock-v2"), 3)
        batch.reset(seed=4)
        actions = np.random.default_rng(5).integers(0, 7, (80, 3, batch.n_uavs))
        out = []
        for a in actions:
            res = batch.step(a)
            out += [res.rewards.copy(), res.coverage.copy(), np.array(batch.observations("position"))]
        return out, batch.simulators[0]._first_areas[0].memo

    kept, memo = play()
    assert len(memo["failed"]) >= 2 and memo["tbs_tables"]  # both failures were kept and reused
    monkeypatch.setattr(aftershock, "_FAILED_KEPT", 0)
    monkeypatch.setattr(batch_world, "_TBS_TABLES_KEPT", 0)
    fresh, memo = play()
    assert not memo["failed"] and not memo["tbs_tables"]
    assert len(kept) == len(fresh) and all(np.array_equal(a, b) for a, b in zip(kept, fresh))
