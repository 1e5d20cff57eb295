"""``cem_placement``: the cross-entropy update, the targets, the search against brute force, files."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from uavrl.agents import registry, run_episode
from uavrl.agents.baselines import MECHoverAgent
from uavrl.agents.cem_placement import CEMPlacementAgent, elite_update, initial_sigma, ranking, snap_targets

from uavrl.config import preset
from uavrl.errors import ConfigError, FileError
from uavrl.simulator import Simulator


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
def test_snap_targets_is_the_nearest_node_of_each_area_by_brute_force():
    sim = small_sim(**{"uav.grid_cell_m": 50.0})
    centres = MECHoverAgent.plan_targets(sim)
    every = list(itertools.product(range(sim.grid.nx), range(sim.grid.ny)))
    nodes = [np.array([node for node in every if sim.masks.allowed(n, *node)]) for n in range(sim.n_uavs)]
    rng = np.random.default_rng(1)
    for _ in range(5):
        offsets = rng.normal(scale=8.0, size=(sim.n_uavs, 3))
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
    agent = registry.make("cem_placement", sim, {}, 0)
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
        registry.make("cem_placement", small_sim(), {key: value}, 0)
