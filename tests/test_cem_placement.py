"""``cem_placement``: the cross-entropy update, the targets, the search against brute force, files."""

from __future__ import annotations

import itertools
import json
from types import SimpleNamespace

import numpy as np
import pytest
from uavrl.agents import registry, run_episode
from uavrl.agents.baselines import MECHoverAgent
from uavrl.agents.cem_placement import CEMPlacementAgent, elite_update, initial_sigma, ranking, snap_targets

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError, FileError
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import make_simulator


def small_sim(battery: int = 60, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": battery, **over})
    return Simulator(cfg, 0, record_trajectory=False)


# -- the update ----------------------------------------------------------------------------------
def test_ranking_orders_by_coverage_then_return_then_index():
    fitness = np.array([[0.5, -3.0], [0.7, -9.0], [0.5, -1.0], [0.7, -9.0], [0.2, 0.0]])
    assert ranking(fitness).tolist() == [1, 3, 2, 0, 4]


def test_elite_update_is_the_elites_mean_and_deviation_blended_and_floored():
    rng = np.random.default_rng(0)
    samples = rng.normal(size=(10, 2, 3))
    fitness = np.stack([np.arange(10.0), np.zeros(10)], axis=1)  # candidate 9 best, then 8, 7
    mean0, sigma0 = np.full((2, 3), 4.0), np.full((2, 3), 2.0)
    mean, sigma = elite_update(samples, fitness, mean0, sigma0, 0.3, 0.7, 0.0)
    elite = samples[[9, 8, 7]]  # ceil(0.3 * 10) = 3, computed by hand
    np.testing.assert_allclose(mean, 0.7 * elite.mean(axis=0) + 0.3 * 4.0)
    np.testing.assert_allclose(sigma, 0.7 * elite.std(axis=0) + 0.3 * 2.0)
    # smoothing 1: the elites alone; a floor above every deviation sets them all
    mean, sigma = elite_update(samples, fitness, mean0, sigma0, 0.3, 1.0, 5.0)
    np.testing.assert_allclose(mean, elite.mean(axis=0))
    assert (sigma == 5.0).all()
    # a tiny fraction still keeps one elite: the mean jumps to the best candidate
    mean, sigma = elite_update(samples, fitness, mean0, sigma0, 1e-6, 1.0, 0.0)
    np.testing.assert_allclose(mean, samples[9])
    assert (sigma == 0.0).all()


# -- the policy's targets ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "scale, draws", [(8.0, 5), (40.0, 40)]
)  # near the centres, and far outside the areas
def test_snap_targets_is_the_nearest_node_of_each_area_by_brute_force(scale, draws):
    sim = small_sim(**{"uav.grid_cell_m": 50.0})
    centres = MECHoverAgent.plan_targets(sim)
    every = list(itertools.product(range(sim.grid.nx), range(sim.grid.ny)))
    nodes = [np.array([node for node in every if sim.masks.allowed(n, *node)]) for n in range(sim.n_uavs)]
    rng = np.random.default_rng(1)
    for _ in range(draws):
        offsets = rng.normal(scale=scale, size=(sim.n_uavs, 3))
        got = snap_targets(sim, centres, offsets)
        want = centres + offsets
        for n in range(sim.n_uavs):
            best = np.hypot(nodes[n][:, 0] - want[n, 0], nodes[n][:, 1] - want[n, 1]).min()
            assert sim.masks.allowed(n, int(got[n, 0]), int(got[n, 1]))
            assert np.hypot(got[n, 0] - want[n, 0], got[n, 1] - want[n, 1]) == pytest.approx(best)
            assert got[n, 2] == min(max(round(want[n, 2]), 0), sim.grid.n_levels - 1)
    assert (snap_targets(sim, centres, np.zeros((sim.n_uavs, 3))) == centres).all()  # offset 0: the centres


def test_initial_sigma_is_a_fraction_of_each_area_and_of_the_altitude_range():
    sim = small_sim()
    sigma = initial_sigma(sim, 0.5)
    for n in range(sim.n_uavs):
        cells = sim.masks.cells(n)
        half = max((cells[:, 0].max() - cells[:, 0].min()) / 2, (cells[:, 1].max() - cells[:, 1].min()) / 2)
        assert sigma[n, 0] == sigma[n, 1] == pytest.approx(0.5 * half)
    assert sigma[:, 2].tolist() == pytest.approx([0.5 * (sim.grid.n_levels - 1) / 2] * sim.n_uavs)


# -- training ------------------------------------------------------------------------------------
def test_every_training_episode_flies_one_candidate_and_scores_it_by_its_final_coverage():
    sim = small_sim(battery=200)  # long enough to reach every candidate's targets here
    agent = CEMPlacementAgent(sim, {"population": 4, "sigma_init": 0.2}, seed=3)
    seen = []

    def check(record):
        offsets = agent.samples[len(agent.fitness) - 1]
        targets = snap_targets(sim, agent._centres.targets, offsets)
        seen.append((record.coverage_final, sim.evaluate_at(targets).sum() / sim.n_targets))
        assert (sim.positions == targets).all()  # flown to the candidate's nodes and hovering there
        assert agent.fitness[-1, 0] == record.coverage_final
        assert agent.fitness[-1, 1] == pytest.approx(record.system_reward)

    agent.learn(6, check)
    assert agent.episode == 6 and agent.env_steps == 6 * 200
    assert agent.generation == 1 and len(agent.fitness) == 2  # one full generation, two of the next
    assert all(a == pytest.approx(b) for a, b in seen)  # an episode's final coverage is its placement's
    best = max(range(6), key=lambda i: seen[i][0])
    assert agent.best_fitness[0] == seen[best][0]


def test_the_search_finds_the_brute_force_best_placement_of_one_uav():
    """One UAV, a 100 m grid: every node and level is tried by brute force; CEM reaches the best."""
    over = {"uav.grid_cell_m": 100.0, "clustering.n_uavs": 1}
    sim = small_sim(battery=60, **over)
    assert sim.n_uavs == 1
    brute = max(
        int(sim.evaluate_at(np.array([[ix, iy, z]])).sum())
        for ix, iy in sim.masks.cells(0)
        for z in range(sim.grid.n_levels)
    )
    centres = int(sim.evaluate_at(MECHoverAgent.plan_targets(sim)).sum())
    agent = CEMPlacementAgent(sim, {"population": 20, "elite_frac": 0.2}, seed=0)
    agent.learn(200)
    run_episode(agent, sim, seed=0)
    assert sim.stats.coverage * sim.n_targets == pytest.approx(brute)
    assert brute > centres  # the circle centre is not already the answer on this layout


def test_act_flies_to_the_best_candidate_or_to_the_mean():
    sim = small_sim(battery=120)
    agent = CEMPlacementAgent(sim, {"population": 5}, seed=0)
    agent.learn(10)
    run_episode(agent, sim, seed=0)
    assert (sim.positions == snap_targets(sim, agent._centres.targets, agent.best)).all()
    assert sim.stats.coverage == agent.best_fitness[0]
    mean_agent = CEMPlacementAgent(sim, {"population": 5, "act_on": "mean"}, seed=0)
    mean_agent.learn(10)
    run_episode(mean_agent, sim, seed=0)
    assert (sim.positions == snap_targets(sim, mean_agent._centres.targets, mean_agent.mean)).all()


def test_an_untrained_agent_flies_to_the_circle_centres():
    sim = small_sim(battery=120)
    agent = registry.make_direct("cem_placement", sim, {}, 0)
    run_episode(agent, sim, seed=0)
    assert (sim.positions == MECHoverAgent.plan_targets(sim)).all()


def test_the_same_seed_gives_the_same_search_and_another_seed_another():
    def searched(seed):
        agent = CEMPlacementAgent(small_sim(), {"population": 4}, seed=seed)
        agent.learn(9)
        return agent.mean.copy(), agent.best.copy()

    a, b, c = searched(0), searched(0), searched(1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


# -- files ---------------------------------------------------------------------------------------
def test_checkpoint_mid_generation_resumes_exactly(tmp_path):
    whole = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    whole.learn(10)
    broken = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    broken.learn(6)  # one generation and half of the next
    broken.checkpoint(tmp_path / "ck.npz")
    resumed = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    resumed.restore(tmp_path / "ck.npz")
    assert resumed.episode == 6 and resumed.generation == 1 and len(resumed.fitness) == 2
    resumed.learn(10)
    for key in ("mean", "sigma", "best", "best_fitness", "samples", "fitness"):
        assert np.array_equal(getattr(resumed, key), getattr(whole, key)), key
    assert resumed.env_steps == whole.env_steps


def test_save_and_load_give_the_same_policy(tmp_path):
    sim = small_sim(battery=120)
    agent = CEMPlacementAgent(sim, {"population": 4}, seed=0)
    agent.learn(8)
    agent.save(tmp_path / "agent.npz")
    other = CEMPlacementAgent(small_sim(battery=120), {"population": 4}, seed=5)
    other.load(tmp_path / "agent.npz")
    run_episode(agent, sim, seed=0)
    a = sim.positions.copy()
    run_episode(other, sim, seed=0)
    assert (sim.positions == a).all()


@pytest.mark.parametrize("method", ["load", "restore"])
@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"not a zip",
        "wrong_shape",
        "nan",
        "other_keys",
    ],
)
def test_bad_files_are_one_line_errors(tmp_path, method, content):
    sim = small_sim()
    agent = CEMPlacementAgent(sim, {"population": 4}, seed=0)
    path = tmp_path / "f.npz"
    n = sim.n_uavs
    good = {"mean": np.zeros((n, 3)), "best": np.zeros((n, 3)), "best_fitness": np.zeros(2)}
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content == "wrong_shape":
        np.savez(path, **{**good, "mean": np.zeros((n + 1, 3))})
    elif content == "nan":
        np.savez(path, **{**good, "best": np.full((n, 3), np.nan)})
    elif content == "other_keys":
        np.savez(path, q=np.zeros(3))
    else:
        np.savez(path, q=np.zeros(3))
    before = agent.mean.copy()
    with pytest.raises(FileError) as info:
        getattr(agent, method)(path)
    assert "\n" not in str(info.value) and str(path.name) in str(info.value)
    assert np.array_equal(agent.mean, before)  # nothing changed by a refused file


def test_a_saved_policy_is_not_a_checkpoint(tmp_path):
    agent = CEMPlacementAgent(small_sim(), {"population": 4}, seed=0)
    agent.learn(5)
    agent.save(tmp_path / "agent.npz")
    other = CEMPlacementAgent(small_sim(), {"population": 4}, seed=0)
    with pytest.raises(FileError, match="incomplete"):
        other.restore(tmp_path / "agent.npz")
    assert other.episode == 0 and len(other.samples) == 0
    assert not other.mean.any() and not other.best.any()  # nothing of the refused file was taken


def test_a_missing_file_is_a_one_line_error(tmp_path):
    agent = CEMPlacementAgent(small_sim(), {}, seed=0)
    for method in ("load", "restore"):
        with pytest.raises(FileError, match="missing|not found|no such"):
            getattr(agent, method)(tmp_path / "absent.npz")


@pytest.mark.parametrize(
    "key, value",
    [
        ("population", 1),
        ("population", 2.5),
        ("population", "ten"),
        ("elite_frac", 0.0),
        ("elite_frac", 1.5),
        ("sigma_init", 0.0),
        ("sigma_init", -1.0),
        ("sigma_min", -0.1),
        ("sigma_min", float("nan")),
        ("smoothing", 0.0),
        ("smoothing", 2.0),
        ("act_on", "median"),
        ("no_such_key", 1),
    ],
)
def test_every_bad_hyperparameter_is_refused_naming_it(key, value):
    with pytest.raises(ConfigError, match=f"agents.cem_placement.{key}"):
        registry.make_direct("cem_placement", small_sim(), {key: value}, 0)


# -- from a second reading: bad checkpoints, the best candidate, new layouts, moving worlds -----
STATE = ("mean", "sigma", "best", "best_fitness", "samples", "fitness", "generation", "episode", "env_steps")


def snapshot(agent):
    return {k: np.array(getattr(agent, k)).copy() for k in STATE}


# -- files that must be refused, changing nothing ------------------------------------------------
def _checkpoint(tmp_path, population=4, episodes=6):
    a = CEMPlacementAgent(small_sim(), {"population": population}, seed=2)
    a.learn(episodes)
    a.checkpoint(tmp_path / "ck.npz")
    with np.load(tmp_path / "ck.npz") as f:
        return {k: f[k] for k in f.files}


BAD = {
    "fitness_nan": lambda d: {"fitness": np.full_like(d["fitness"], np.nan)},
    "best_fitness_nan": lambda d: {"best_fitness": np.array([np.nan, np.nan])},
    "best_fitness_coverage_inf": lambda d: {"best_fitness": np.array([np.inf, 0.0])},
    "negative_generation": lambda d: {"generation": np.array(-3)},
    "fractional_generation": lambda d: {"generation": np.array(2.7)},
    "more_samples_than_population": lambda d: {"samples": np.zeros((8, *d["mean"].shape))},
    "fewer_samples_than_population": lambda d: {
        "samples": np.zeros((3, *d["mean"].shape)),
        "fitness": np.zeros((3, 2)),
    },
    "samples_nan": lambda d: {"samples": np.full_like(d["samples"], np.nan)},
    "sigma_negative": lambda d: {"sigma": -np.ones_like(d["sigma"])},
    "samples_as_strings": lambda d: {"samples": d["samples"].astype(str)},
    "episode_not_a_number": lambda d: {"episode": np.array("abc")},
    "episode_not_0d": lambda d: {"episode": np.array([1, 2])},
    "episode_negative": lambda d: {"episode": np.array(-5)},
    "elapsed_nan": lambda d: {"elapsed": np.array(np.nan)},
    # these two already pass on the original (they kill mutants M18 and M26)
    "fitness_longer_than_samples": lambda d: {"fitness": np.zeros((len(d["samples"]) + 1, 2))},
    "rng_not_a_state": lambda d: {"rng": np.array(json.dumps({"bit_generator": "SFC64"}))},
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_checkpoint_is_refused_and_changes_nothing(tmp_path, case):
    data = _checkpoint(tmp_path)
    np.savez(tmp_path / "bad.npz", **{**data, **BAD[case](data)})
    agent = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    agent.learn(1)
    before = snapshot(agent)
    rng_before = agent.rng.bit_generator.state
    with pytest.raises(FileError) as info:
        agent.restore(tmp_path / "bad.npz")
    assert "\n" not in str(info.value)
    after = snapshot(agent)
    assert all(np.array_equal(before[k], after[k], equal_nan=True) for k in STATE)
    assert agent.rng.bit_generator.state == rng_before


def test_a_checkpoint_of_another_population_is_refused(tmp_path):
    data = _checkpoint(tmp_path, population=8, episodes=6)
    np.savez(tmp_path / "ck8.npz", **data)
    with pytest.raises(FileError):
        CEMPlacementAgent(small_sim(), {"population": 4}, seed=2).restore(tmp_path / "ck8.npz")


@pytest.mark.parametrize("best_fitness", [[np.nan, 0.0], [np.inf, 0.0], [0.5, np.nan]])
def test_load_refuses_a_fitness_that_is_nan_or_an_infinite_coverage(tmp_path, best_fitness):
    sim = small_sim()
    n = sim.n_uavs
    np.savez(
        tmp_path / "a.npz", mean=np.zeros((n, 3)), best=np.ones((n, 3)), best_fitness=np.array(best_fitness)
    )
    with pytest.raises(FileError):
        CEMPlacementAgent(sim, {}, seed=0).load(tmp_path / "a.npz")


# -- the update ----------------------------------------------------------------------------------
def test_the_elite_count_is_the_ceiling_of_the_fraction():
    rng = np.random.default_rng(0)
    samples = rng.normal(size=(10, 2, 3))
    fitness = np.stack([np.arange(10.0), np.zeros(10)], axis=1)
    mean, _ = elite_update(samples, fitness, np.zeros((2, 3)), np.ones((2, 3)), 0.25, 1.0, 0.0)
    np.testing.assert_allclose(mean, samples[[9, 8, 7]].mean(axis=0))  # ceil(2.5) = 3


# -- the best candidate: scored episodes, scripted -----------------------------------------------
class Scripted:
    """The real simulator, but each episode's (coverage, return) is scripted."""

    def __init__(self, sim, scores):
        self._sim, self._scores, self._cur = sim, iter(scores), None

    def __getattr__(self, key):
        return getattr(self._sim, key)

    def reset(self, seed=None):
        out = self._sim.reset(seed=seed)
        self._cur = next(self._scores)
        return out

    @property
    def stats(self):
        return SimpleNamespace(coverage=self._cur[0], system_return=self._cur[1], steps=self._sim.stats.steps)


@pytest.mark.parametrize(
    "scores, want",
    [
        ([(0.5, -10.0), (0.5, -5.0), (0.5, -5.0), (0.4, 100.0)], 1),  # coverage, then return, then earlier
        ([(0.0, -3.0), (0.0, -3.0), (0.0, -4.0), (0.0, -9.0)], 0),  # nothing covered: still a best
    ],
)
def test_the_best_candidate_is_by_coverage_then_return_then_the_earlier(scores, want):
    sim = small_sim(battery=5)
    agent = CEMPlacementAgent(sim, {"population": 4}, seed=0)
    fake = Scripted(sim, scores)
    for _ in range(3):
        agent.train_episode(fake)
    samples = agent.samples.copy()
    agent.train_episode(fake)
    assert np.array_equal(agent.best, samples[want])
    assert tuple(agent.best_fitness) == scores[want]


# -- targets -------------------------------------------------------------------------------------
def test_on_a_new_layout_every_episode_each_episode_flies_to_its_own_layouts_centres():
    sim = make_simulator("generalize-v1")
    agent = CEMPlacementAgent(sim, {"population": 3, "sigma_init": 0.1}, seed=0)
    layouts = []

    def check(record):
        offsets = agent.samples[len(agent.fitness) - 1]
        layouts.append(sim.layout)
        assert (sim.positions == snap_targets(sim, MECHoverAgent.plan_targets(sim), offsets)).all()

    agent.learn(5, check)
    assert len(set(layouts)) > 1
    ev = make_simulator("generalize-v1", split="eval")
    seen = set()
    for seed in range(4):
        ev.reset(seed=seed)
        agent.reset_episode(ev)
        while not ev.done:
            ev.step(agent.act(agent.observe(ev), ev))
        seen.add(ev.layout)
        assert (
            ev.positions == snap_targets(ev, MECHoverAgent.plan_targets(ev), agent.policy_offsets())
        ).all()
    assert len(seen) > 1


def test_a_moving_world_resumes_exactly(tmp_path):
    """mobile-v1: each episode's world comes from a seed of the agent's generator."""
    whole = CEMPlacementAgent(make_simulator("mobile-v1"), {"population": 4}, seed=1)
    whole.learn(7)
    broken = CEMPlacementAgent(make_simulator("mobile-v1"), {"population": 4}, seed=1)
    broken.learn(5)
    broken.checkpoint(tmp_path / "ck.npz")
    resumed = CEMPlacementAgent(make_simulator("mobile-v1"), {"population": 4}, seed=1)
    resumed.restore(tmp_path / "ck.npz")
    resumed.learn(7)
    for key in ("fitness", "best_fitness", "mean", "sigma"):
        assert np.array_equal(getattr(resumed, key), getattr(whole, key)), key


@pytest.mark.parametrize("kill", [0, 3, 4, 8])  # start, last episode of a generation, just after updates
def test_resume_at_generation_boundaries_is_exact(tmp_path, kill):
    whole = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    whole.learn(10)
    broken = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    broken.learn(kill)
    broken.checkpoint(tmp_path / "ck.npz")
    resumed = CEMPlacementAgent(small_sim(), {"population": 4}, seed=2)
    resumed.restore(tmp_path / "ck.npz")
    resumed.learn(10)
    assert all(np.array_equal(np.asarray(getattr(resumed, k)), np.asarray(getattr(whole, k))) for k in STATE)


def test_service_time_fitness_is_the_mean_served_fraction_over_the_horizon_by_hand():
    """Summed step by step from M_n / M_total_n, with 0 for the steps after an early end."""
    sim = small_sim(battery=40)
    agent = CEMPlacementAgent(sim, {"fitness": "service_time"}, seed=0)
    sim.reset(seed=0)
    total, rng = 0.0, np.random.default_rng(0)
    while not sim.done:
        result = sim.step(rng.integers(0, 7, sim.n_uavs))
        total += float(np.minimum(result.served / sim.m_total, 1.0).mean())
    assert agent.episode_metric(sim) == pytest.approx(total / 40)
    assert CEMPlacementAgent(sim, {}, seed=0).episode_metric(sim) == sim.stats.coverage


def test_training_with_service_time_scores_each_candidate_by_it():
    sim = small_sim(battery=40)
    agent = CEMPlacementAgent(sim, {"population": 3, "fitness": "service_time"}, seed=0)
    seen = []
    agent.learn(
        3, lambda record: seen.append((record.system_reward + sim.n_uavs * record.steps) / (sim.n_uavs * 40))
    )
    np.testing.assert_allclose(agent.fitness[:, 0], seen)


def test_the_named_configurations_differ_only_in_what_they_name():
    from uavrl.experiments.leaderboard import _default_agents

    sim = small_sim()
    base = registry.make_direct("cem_placement", sim, {}, 0).params
    mean = registry.make_direct("cem_placement_mean", sim, {}, 0).params
    service = registry.make_direct("cem_placement_service", sim, {}, 0).params
    assert mean == {**base, "act_on": "mean"} and service == {**base, "fitness": "service_time"}
    agents = _default_agents()
    assert "cem_placement" in agents
    assert "cem_placement_mean" not in agents and "cem_placement_service" not in agents
