"""The certified coverage bound is never below a placement: checked against exhaustive search (on
candidate subsets of real layouts where interference binds, and on a whole small instance), against
the planner's cached plan on a full layout, and its interference floors against brute force."""

from __future__ import annotations

from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments.board.certified import (
    bound_key,
    certified_bound,
    entry_problem,
    mean_certified_bound,
    read_bounds,
    write_bounds,
)
from uavrl.experiments.board.joint_bound import exhaustive

from uavrl.core.config import Config
from uavrl.engine.reference import evaluate_network, uav_distance_m, uav_power_w
from uavrl.engine.simulator import Simulator
from uavrl.radio import channel
from uavrl.radio.links import tbs_power_w
from uavrl.tasks import planner
from uavrl.tasks.certified import _floor, _Instance, coverage_bound, power_falls_with_distance
from uavrl.tasks.registry import get_task, make_simulator
from uavrl.world.scenario import make_scenario


def _random_candidates(sim, rng, per_uav: int, radius: int) -> list[np.ndarray]:
    """per_uav allowed nodes of each UAV within ``radius`` nodes of its area's centre, any level."""
    out = []
    for n in range(sim.n_uavs):
        cells = sim.masks.cells(n)
        centre = cells[np.argmin(np.hypot(*(cells * sim.grid.cell_m - sim.deployment.area_xy_m[n]).T))]
        near = cells[np.abs(cells - centre).max(axis=1) <= radius]
        pick = near[rng.choice(len(near), size=min(per_uav, len(near)), replace=False)]
        levels = rng.integers(0, sim.grid.n_levels, size=len(pick))
        out.append(np.column_stack([pick, levels]).astype(np.int64))
    return out


@pytest.fixture(scope="module")
def voice():
    return make_simulator(get_task("paper-voice-v1"), layout=1000, split="eval")


@pytest.mark.parametrize("seed,per_uav,radius", [(0, 3, 40), (1, 3, 40), (2, 3, 40), (0, 4, 15)])
def test_bound_holds_and_is_tight_on_candidate_subsets(voice, seed: int, per_uav: int, radius: int) -> None:
    """7 UAVs, 3-4 nodes each (2,187-16,384 joint placements, every one scored by the simulator):
    the bound is >= the optimum, below the interference-free count (interference binds here),
    and on these instances equal to the optimum."""
    cand = _random_candidates(voice, np.random.default_rng(seed), per_uav, radius)
    best, _ = exhaustive(voice, cand)
    optimum = round(best * voice.n_targets)
    r = coverage_bound(voice, nodes=cand)
    assert r.served >= optimum
    assert r.interference_free > optimum  # not vacuous: the interference-free count is loose
    assert r.served == optimum
    assert r.found <= optimum
    if r.found:  # the placement the search found is one: the readable reference scores it the same
        state = evaluate_network(voice.deployment, voice.grid.position_m(r.positions))
        assert int(state.uav_served.sum()) == r.found


@pytest.mark.parametrize("seed", [0, 1])
def test_bound_holds_where_interference_is_strong(seed: int) -> None:
    """paper-rate-v1 (every target in range, so only the SINR decides): >= the optimum, within 2."""
    sim = make_simulator(get_task("paper-rate-v1"), layout=1000, split="eval")
    cand = _random_candidates(sim, np.random.default_rng(seed), 3, 40)
    best, _ = exhaustive(sim, cand)
    optimum = round(best * sim.n_targets)
    r = coverage_bound(sim, nodes=cand)
    assert optimum <= r.served <= optimum + 2
    assert r.served < r.interference_free


def test_bound_holds_and_is_tight_where_far_uavs_are_silent(voice) -> None:
    """``channel.out_of_range_uavs: silent`` (the floors' 'a UAV beyond d_thruav puts 0' branch),
    paper-voice-v1's layout, 7 UAVs x 3 candidate nodes: silence changes the optimum, interference
    still binds, and the bound is the exhaustive optimum."""
    cfg = get_task("paper-voice-v1").config().with_overrides({"channel.out_of_range_uavs": "silent"})
    sim = Simulator(scenario=make_scenario(cfg, 1000), record_trajectory=False)
    cand = _random_candidates(sim, np.random.default_rng(1), 3, 40)
    best, _ = exhaustive(sim, cand)
    optimum = round(best * sim.n_targets)
    loud = Simulator(
        scenario=make_scenario(get_task("paper-voice-v1").config(), 1000), record_trajectory=False
    )
    assert optimum != round(exhaustive(loud, cand)[0] * loud.n_targets)  # silence matters here
    r = coverage_bound(sim, nodes=cand)
    assert r.interference_free > optimum  # not vacuous: interference binds
    assert r.served == optimum


def _small_world(layout: int, rate_bps: float, coverage_m: float) -> Simulator:
    """Two UAVs on a 400 m grid, two altitude levels (about 200 nodes each)."""
    cfg = Config().with_overrides(
        {
            "uav.grid_cell_m": 400.0,
            "clustering.n_uavs": 2,
            "users.n_users": 200,
            "channel.rate_threshold_bps": rate_bps,
            "uav.coverage_m": coverage_m,
        }
    )
    return Simulator(scenario=make_scenario(cfg, layout), record_trajectory=False)


def _brute_force_two(sim: Simulator) -> tuple[int, np.ndarray]:
    """The optimum over every pair of nodes, from the readable reference's powers and eq. 15-16
    written out here (numpy, all pairs at once), and its placement."""
    dep = sim.deployment
    cfg = dep.scenario.config
    ch = cfg.channel
    levels = np.arange(sim.grid.n_levels)
    nodes = [np.array([[x, y, z] for x, y in sim.masks.cells(n) for z in levels]) for n in range(2)]
    targets, owner = dep.target_users, dep.target_owner
    noise = channel.dbm_to_watt(channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz))
    i_tbs = tbs_power_w(dep.scenario)[:, targets].sum(axis=0)
    power = [uav_power_w(dep, sim.grid.position_m(v))[:, targets] for v in nodes]
    dist = [uav_distance_m(dep, sim.grid.position_m(v))[:, targets] for v in nodes]
    total = np.zeros((len(nodes[0]), len(nodes[1])), dtype=np.int64)
    for n in range(2):
        j = owner == n
        in_range = dist[n][:, j] <= cfg.uav.coverage_m
        gamma = 2.0 ** (ch.rate_threshold_bps * np.maximum(in_range.sum(axis=1), 1) / ch.bandwidth_hz) - 1.0
        sinr = power[n][:, None, j] / (i_tbs[j] + power[1 - n][None, :, j] + noise)  # (own node, other, T)
        served = ((sinr >= gamma[:, None, None]) & in_range[:, None, :]).sum(axis=2)
        total += served if n == 0 else served.T
    total[(nodes[0][:, None, :] == nodes[1][None, :, :]).all(axis=2)] = -1  # no shared node
    a, b = np.unravel_index(np.argmax(total), total.shape)
    return int(total.max()), np.array([nodes[0][a], nodes[1][b]])


@pytest.mark.parametrize(
    "layout,rate_bps,coverage_m", [(0, 4750.0, 1200.0), (1, 4750.0, 2500.0), (0, 12200.0, 1e5)]
)
def test_bound_equals_the_optimum_of_a_whole_small_instance(
    layout: int, rate_bps: float, coverage_m: float
) -> None:
    """Every node of both areas at both levels (about 40,000 placements): the bound is the optimum."""
    sim = _small_world(layout, rate_bps, coverage_m)
    optimum, where = _brute_force_two(sim)
    assert sim.evaluate_at(where).sum() == optimum  # the brute force scores as the simulator does
    r = coverage_bound(sim)
    assert r.served == optimum
    assert r.complete


def test_bound_is_above_the_planner_and_the_circle_centres_on_a_full_layout() -> None:
    """paper-v1 layout 1000, every node (about 2.4 million over 7 UAVs): the bound is >= the
    planner's cached placement and the circle centres, <= the interference-free bound."""
    from uavrl.experiments.board.references import load_references, reference_key

    task = get_task("paper-v1")
    sim = make_simulator(task, layout=1000, split="eval")
    r = coverage_bound(sim)
    centres = sim.evaluate_at(planner.circle_centres(sim)).sum()
    assert r.served >= centres
    assert r.coverage <= planner.interference_free_bound(sim) + 1e-12
    plan = load_references(Path("docs")).get(reference_key(task, 1000))
    if plan is not None:
        assert r.served >= sim.evaluate_at(np.asarray(plan["positions"])).sum()
    assert r.found <= r.served


def test_floors_are_below_every_eligible_node(voice) -> None:
    """The hull-of-tiles floor at every target is <= the least power over the eligible nodes, by
    brute force over the nodes (every UAV, the nodes of a random half of the tiles)."""
    cand = _random_candidates(voice, np.random.default_rng(3), 60, 60)
    inst = _Instance(voice, cand)
    rng = np.random.default_rng(0)
    for k in range(voice.n_uavs):
        x0, x1, y0, y1, z, _ = inst.tiles[k]
        ok = rng.random(len(x0)) < 0.5
        ok[0] = True
        out = np.empty(voice.n_targets)
        assert _floor(inst.model, x0, x1, y0, y1, z, ok, out)
        nodes = inst.nodes[k][ok[inst.node_tile[k]]]
        power = uav_power_w(voice.deployment, voice.grid.position_m(nodes))[:, voice.deployment.target_users]
        brute = power.min(axis=0)
        assert np.all(out <= brute * (1 + 1e-12))
        assert np.all(out > 0)


def test_a_power_that_rises_with_distance_is_refused() -> None:
    model = namedtuple("M", "power_table")
    falling = np.array([[[3.0, 2.0], [2.0, 1.0]]])
    rising = np.array([[[1.0, 2.0], [2.0, 3.0]]])
    assert power_falls_with_distance(model(falling))
    assert not power_falls_with_distance(model(rising))


def test_a_power_that_differs_between_offsets_at_one_distance_is_refused() -> None:
    """Offsets (0, 5) and (3, 4) are both 5 nodes away: a floor from a far vertex at (0, 5) is a
    floor for a node at (3, 4) only if the power there is no larger. A table falling along the
    offsets' stable sort order but with 4.5 W at (0, 5) and 3.85 W at (3, 4) must be refused; one
    whose equal distances differ by rounding only is accepted."""
    model = namedtuple("M", "power_table")
    i, j = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    isotropic = 100.0 / (1.0 + i * i + j * j)
    assert power_falls_with_distance(model(isotropic[None]))
    skewed = isotropic.copy()
    skewed[0, 5] = 4.5  # between the 5-node distance's 3.85 W and the sqrt(20)-node one's 4.76 W
    assert np.all(np.diff(skewed.ravel()[np.argsort((i * i + j * j).ravel(), kind="stable")]) <= 0)
    assert not power_falls_with_distance(model(skewed[None]))
    rounded = isotropic.copy()
    rounded[0, 5] = np.nextafter(rounded[0, 5], 0.0)  # (3, 4) now 1 ulp above (0, 5), sorted after it
    assert power_falls_with_distance(model(rounded[None]))


def test_nearest_association_is_refused() -> None:
    sim = make_simulator(get_task("paper-voice-v1"), layout=1000, split="eval")
    object.__setattr__(sim.deployment, "association", "nearest")
    with pytest.raises(ValueError, match="cluster association"):
        coverage_bound(sim)


def test_the_cache_keeps_sound_entries_only(tmp_path: Path) -> None:
    task = get_task("paper-v1")
    good = {
        "served": 176,
        "targets": 200,
        "coverage": 0.88,
        "interference_free": 176,
        "found": 176,
        "known": 176,
        "complete": True,
        "splits": 36,
        "propagations": 1,
        "seconds": 1.5,
    }
    assert entry_problem(good) is None
    for field, value in [
        ("served", 177),
        ("served", 170),
        ("coverage", 0.5),
        ("seconds", -1.0),
        ("complete", 1),
    ]:
        assert entry_problem({**good, field: value}) is not None
    assert entry_problem({**good, "extra": 1}) is not None
    path = tmp_path / "leaderboard" / "bounds.json"
    key = bound_key(task, 1000)
    write_bounds(path, {key: good, "bad": {**good, "served": 300}})
    assert read_bounds(path) == {key: good}
    assert certified_bound(task, 1000, docs=tmp_path, compute=False) == 0.88
    assert mean_certified_bound(task, [1000], docs=tmp_path) == 0.88
    assert np.isnan(mean_certified_bound(task, [1000, 1001], docs=tmp_path))
    assert np.isnan(certified_bound(task, 1001, docs=tmp_path, compute=False))
    assert np.isnan(certified_bound(get_task("mobile-v1"), 1000, docs=tmp_path))
    path.write_text("{not json")
    assert read_bounds(path) == {}


@pytest.fixture(scope="module")
def urban3gpp():
    return make_simulator(get_task("urban-3gpp-v1"), layout=1000, split="eval")


@pytest.mark.parametrize("seed,per_uav,radius", [(0, 4, 60), (1, 4, 60), (2, 5, 30), (3, 4, 100)])
def test_bound_holds_where_counts_do_not_pin_a_uav_down(
    urban3gpp, seed: int, per_uav: int, radius: int
) -> None:
    """urban-3gpp-v1 (almost every node serves almost every target alone, so only the floors
    and the spatial splits can bite): 6 UAVs x 4-5 candidate nodes (4,096-15,625 joint
    placements, every one scored by the simulator): the bound is the optimum, far below the
    interference-free count."""
    cand = _random_candidates(urban3gpp, np.random.default_rng(seed), per_uav, radius)
    best, _ = exhaustive(urban3gpp, cand)
    optimum = round(best * urban3gpp.n_targets)
    r = coverage_bound(urban3gpp, nodes=cand, max_splits=2000, max_propagations=2000)
    assert r.interference_free > optimum + 50  # not vacuous: interference binds hard here
    assert r.complete
    assert r.served == optimum  # tight: 321-376 against an interference-free 432-510
    assert r.found == optimum


@pytest.mark.parametrize(
    "task,cell_m,users,layout",
    [
        ("urban-3gpp-v1", 500.0, 600, 0),
        ("urban-3gpp-v1", 500.0, 600, 1),
        ("urban-3gpp-v1", 500.0, 600, 2),
        ("urban-3gpp-v1", 400.0, 600, 3),
        ("urban-3gpp-v1", 450.0, 600, 4),
        ("urban-3gpp-v1", 450.0, 600, 5),
    ],
)
def test_bound_is_the_optimum_of_whole_instances_where_interference_binds(
    task: str, cell_m: float, users: int, layout: int
) -> None:
    """Three UAVs on a coarse grid, every node of every area at every level (every joint
    placement scored by the simulator): interference binds (the interference-free count is above
    the optimum) and the bound, which splits down to single nodes here, is the optimum."""
    cfg = (
        get_task(task)
        .config()
        .with_overrides({"uav.grid_cell_m": cell_m, "clustering.n_uavs": 3, "users.n_users": users})
    )
    sim = Simulator(scenario=make_scenario(cfg, layout), record_trajectory=False)
    levels = np.arange(sim.grid.n_levels)
    cand = [np.array([[x, y, z] for x, y in sim.masks.cells(n) for z in levels]) for n in range(3)]
    best, _ = exhaustive(sim, cand)
    optimum = round(best * sim.n_targets)
    r = coverage_bound(sim, max_splits=5000, max_propagations=5000)
    assert r.interference_free > optimum  # not vacuous
    assert r.complete
    assert r.served == optimum
    assert r.found == optimum


def test_tile_bounds_are_above_every_node_of_the_tile(voice) -> None:
    """A tile's (and a block's) upper bound under random floors is >= what each of its nodes
    serves, node by node (paper-voice-v1, every UAV, a random interference added per target)."""
    from uavrl.tasks.certified import _box_upper, _served_from

    cand = _random_candidates(voice, np.random.default_rng(5), 80, 60)
    inst = _Instance(voice, cand)
    rng = np.random.default_rng(1)
    for k in range(voice.n_uavs):
        extra = rng.random(voice.n_targets) * 10.0 ** rng.uniform(-14, -9, voice.n_targets)
        own = inst.own[k]
        served = np.array(
            [_served_from(inst.model, own, *map(int, v), extra) for v in inst.nodes[k]], dtype=np.int64
        )
        big = len(own) + 1
        for u in range(len(inst.tgeo[k])):
            assert (
                _box_upper(inst.model, own, inst.tgeo[k], u, extra, big)
                >= served[inst.node_tile[k] == u].max()
            )
        tiles_block = np.empty(len(inst.tgeo[k]), dtype=np.int64)
        for b in range(len(inst.bgeo[k])):
            tiles_block[inst.block_tiles[k][inst.block_start[k][b] : inst.block_start[k][b + 1]]] = b
        for b in range(len(inst.bgeo[k])):
            inside = tiles_block[inst.node_tile[k]] == b
            assert _box_upper(inst.model, own, inst.bgeo[k], b, extra, big) >= served[inside].max()


def test_the_tightest_sound_version_is_used(tmp_path: Path) -> None:
    """An entry of the earlier search is a proven bound too: the least of the versions is used."""
    from uavrl.experiments.board.certified import SOUND_VERSIONS, tightest_entry

    task = get_task("paper-v1")
    old = {
        "served": 178,
        "targets": 200,
        "coverage": 0.89,
        "interference_free": 180,
        "found": 0,
        "known": 176,
        "complete": False,
        "splits": 9,
        "propagations": 1,
        "seconds": 1.0,
    }
    new = {**old, "served": 177, "coverage": 0.885, "found": 177, "positions": [[1, 2, 3]] * 7}
    assert entry_problem(new) is None
    assert entry_problem({**new, "positions": [[1, 2]]}) is not None
    assert entry_problem({**new, "positions": [[1, 2, -3]]}) is not None
    assert SOUND_VERSIONS[0] == 1 and len(SOUND_VERSIONS) == 2
    path = tmp_path / "leaderboard" / "bounds.json"
    write_bounds(path, {bound_key(task, 1000, 1): old, bound_key(task, 1000): new})
    assert certified_bound(task, 1000, docs=tmp_path, compute=False) == 0.885
    write_bounds(path, {bound_key(task, 1000): {**new, "served": 179, "coverage": 0.895}})
    assert tightest_entry(task, 1000, read_bounds(path))["served"] == 178
    assert mean_certified_bound(task, [1000], docs=tmp_path) == 0.89
    write_bounds(path, {bound_key(task, 1001, 0): old})  # version 0 is not sound
    assert np.isnan(certified_bound(task, 1001, docs=tmp_path, compute=False))


def test_a_found_placement_above_the_reference_is_listed(tmp_path: Path) -> None:
    """A bound entry's placement is re-scored by the simulator and listed where it serves more
    than the reference plan cached beside it (or no plan is cached), never where the plan is at
    least as good."""
    import json

    from uavrl.experiments.board.certified import placements_above_references
    from uavrl.experiments.board.references import docs_cache_path, load_references, reference_key

    task = get_task("paper-v1")
    sim = make_simulator(task, layout=1000, split="eval")
    centres = planner.circle_centres(sim)
    served = int(sim.evaluate_at(centres).sum())
    entry = {
        "served": 200,
        "targets": 200,
        "coverage": 1.0,
        "interference_free": 200,
        "found": served,
        "known": 0,
        "complete": False,
        "splits": 1,
        "propagations": 0,
        "seconds": 1.0,
        "positions": centres.tolist(),
    }
    write_bounds(tmp_path / "leaderboard" / "bounds.json", {bound_key(task, 1000): entry})
    rows = placements_above_references([task, get_task("mobile-v1")], docs=tmp_path)
    assert [(r["task"], r["layout"], r["found"], r["planner"]) for r in rows] == [
        ("paper-v1", 1000, served, None)
    ]
    plans = docs_cache_path(tmp_path)
    real = load_references(Path("docs"))[reference_key(task, 1000)]  # a sound plan entry's fields
    below = {**real, "planner": (served - 1) / 200, "positions": centres.tolist()}
    plans.write_text(json.dumps({reference_key(task, 1000): below}))
    assert reference_key(task, 1000) in load_references(tmp_path)
    assert [r["planner"] for r in placements_above_references([task], docs=tmp_path)] == [served - 1]
    plans.write_text(json.dumps({reference_key(task, 1000): {**below, "planner": served / 200}}))
    assert placements_above_references([task], docs=tmp_path) == []
