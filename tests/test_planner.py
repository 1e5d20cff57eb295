"""The reference planner and the interference-free bound."""

from __future__ import annotations

import numpy as np

from uavrl.radio import channel
from uavrl.radio.links import tbs_power_w
from uavrl.radio.models import AL_HOURANI
from uavrl.tasks import planner
from uavrl.tasks import registry as tasks


def test_planner_never_below_the_circle_centres_on_any_evaluation_layout():
    task = tasks.get_task("paper-1level")
    for layout in task.eval_layouts:
        sim = tasks.make_simulator(task, layout, split="eval")
        centres = planner.circle_centres(sim)
        centre_cov = sim.coverage(sim.set_positions(centres).served)
        plan = planner.plan(sim, restarts=0)
        assert plan.start_coverage == centre_cov
        assert plan.coverage >= centre_cov
        # the plan's coverage is what the simulator gives at its positions
        assert sim.coverage(sim.set_positions(plan.positions).served) == plan.coverage
        assert plan.coverage <= planner.interference_free_bound(sim) + 1e-12


def test_planner_with_altitude_levels_improves_and_stays_legal():
    sim = tasks.make_simulator("paper-voice", 0)
    plan = planner.plan(sim, restarts=0)
    assert plan.coverage >= plan.start_coverage
    for n, (ix, iy, iz) in enumerate(plan.positions):
        assert sim.masks.allowed(n, ix, iy) and 0 <= iz < sim.grid.n_levels
    assert len({tuple(p) for p in plan.positions}) == sim.n_uavs  # distinct nodes


SMALL = {"channel.rate_threshold_bps": 8000.0}


def test_bound_equals_brute_force_alone_and_bounds_every_joint_placement(small_urban):
    sim = small_urban(SMALL)
    dep = sim.deployment
    bound = planner.interference_free_bound(sim)
    # brute force, from the channel formulas: each UAV alone at every node of its area
    cfg = sim.config
    ch = cfg.channel
    targets = dep.targets_xy_m
    tbs_int = tbs_power_w(dep.scenario)[:, dep.target_users].sum(axis=0)
    noise = float(channel.dbm_to_watt(channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)))
    alone_best = []
    for n in range(sim.n_uavs):
        own = dep.target_owner == n
        best = 0
        for ix, iy in sim.masks.cells(n):
            for z in sim.grid.z_levels_m:
                dx = targets[:, 0] - ix * sim.grid.cell_m
                dy = targets[:, 1] - iy * sim.grid.cell_m
                dz = z - cfg.users.height_m
                in_range = own & (np.sqrt(dx * dx + dy * dy + dz * dz) <= cfg.uav.coverage_m)
                p = AL_HOURANI.power_w(AL_HOURANI.record(cfg), dx, dy, dz)
                rate = channel.shannon_rate_bps(ch.bandwidth_hz, in_range.sum(), p / (tbs_int + noise))
                best = max(best, int((in_range & (rate >= ch.rate_threshold_bps)).sum()))
        alone_best.append(best)
    assert bound == min(sum(alone_best), sim.n_targets) / sim.n_targets
    # no joint placement (a random sample of them) beats it
    rng = np.random.default_rng(0)
    cells = [sim.masks.cells(n) for n in range(sim.n_uavs)]
    for _ in range(200):
        pos = np.array([[*c[rng.integers(len(c))], rng.integers(sim.grid.n_levels)] for c in cells])
        if len({tuple(p) for p in pos}) < len(pos):
            continue
        assert sim.coverage(sim.set_positions(pos).served) <= bound + 1e-12


def test_planner_finds_the_brute_force_optimum_of_tiny_layouts(small_urban):
    for seed in (0, 10):  # two UAVs each; the bound is not tight on them
        sim = small_urban(SMALL, seed=seed)
        assert sim.n_uavs == 2
        search = planner._Search(sim, coarse=1, coarse_levels=1, window=3)
        every = [planner._nodes(sim.masks.cells(n), np.arange(sim.grid.n_levels)) for n in range(2)]
        best = 0
        for node in every[0]:  # every node of UAV 0, and for each every node of UAV 1
            pos = np.array([node, every[1][0]])
            search.evaluate(pos)
            _, served, _ = search._scan(pos, 1, every[1])
            best = max(best, served)
        assert planner.plan(sim, restarts=2).served == best
