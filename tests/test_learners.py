"""The learners' observations (``local``, the global state) against loops written out by hand,
and MAPPO: determinism per seed on CPU, checkpoint/resume equal to an uninterrupted run, files
without pickles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.base import run_episode

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.observation import (
    FEATURES,
    LOCAL_K,
    NEAREST_UAVS,
    global_state,
    local_map,
    nearest_uavs,
    observe,
    state_size,
)
from uavrl.engine.simulator import Simulator
from uavrl.envs.pettingzoo_env import UAVBSParallelEnv


def small_sim(steps: int = 12, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160, **over})
    return Simulator(cfg, 0, record_trajectory=False)


def _moved(sim: Simulator, steps: int = 15, seed: int = 0) -> Simulator:
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(rng.integers(0, 7, sim.n_uavs))
    return sim


@pytest.fixture(scope="module")
def moved_sim() -> Simulator:
    return _moved(small_sim(steps=100))


def test_local_map_matches_a_loop_over_the_ues(moved_sim):
    sim = moved_sim
    dep = sim.deployment
    state = sim.network_state()  # the readable reference evaluation, not the fast path
    k, half = LOCAL_K, sim.config.uav.coverage_m
    cell = 2 * half / k
    expected = np.zeros((sim.n_uavs, 2, k, k))
    pos = sim.positions_m()
    for n in range(sim.n_uavs):
        for t, user in enumerate(dep.target_users):
            serving = int(state.serving[user])
            served = bool(state.served[user]) and 0 <= serving < sim.n_uavs
            i = min(max(math.floor((dep.targets_xy_m[t, 0] - pos[n, 0] + half) / cell), 0), k - 1)
            j = min(max(math.floor((dep.targets_xy_m[t, 1] - pos[n, 1] + half) / cell), 0), k - 1)
            if dep.target_owner[t] == n and not served:
                expected[n, 0, i, j] += 1
            if served and serving != n:
                expected[n, 1, i, j] += 1
        expected[n] = np.minimum(expected[n] / dep.m_total[n], 1.0)
    got = local_map(sim)
    np.testing.assert_allclose(got, expected, atol=1e-6)
    # every unserved UE of a UAV's cluster is on its map (far ones on the border cells), and a
    # cell of channel 0 never holds more than M_total_n, so nothing is clipped away
    unserved = dep.m_total - state.uav_served
    counts = (got[:, 0] * dep.m_total[:, None, None]).sum(axis=(1, 2))
    np.testing.assert_allclose(counts, unserved, atol=1e-4)
    far = np.abs(dep.targets_xy_m[None] - pos[:, None, :2]).max(axis=2) > half
    assert far.any()  # some UEs are off the map, so the border rule is exercised
    assert (got[:, 0] > 0).any() and (got[:, 1] > 0).any()


def test_nearest_uavs_by_hand(moved_sim):
    sim = moved_sim
    pos = sim.positions_m()
    got = nearest_uavs(sim)
    scale = 2 * sim.config.uav.coverage_m
    for n in range(sim.n_uavs):
        others = sorted((float(np.linalg.norm(pos[m] - pos[n])), m) for m in range(sim.n_uavs) if m != n)
        for row, (_, m) in enumerate(others[:NEAREST_UAVS]):
            np.testing.assert_allclose(got[n, row], np.clip((pos[m] - pos[n]) / scale, -1, 1), atol=1e-6)


def test_observation_shapes_and_bounds(moved_sim):
    sim = moved_sim
    n = sim.n_uavs
    assert FEATURES["local"] == 9 + 2 * LOCAL_K**2 + 3 * NEAREST_UAVS == 260
    obs = observe(sim, "local")
    assert obs.shape == (n, 260) and obs.dtype == np.float32
    assert obs.min() >= -1 and obs.max() <= 1
    np.testing.assert_array_equal(obs[:, :9], observe(sim, "rich"))
    grid = obs[:, 9 : 9 + 2 * LOCAL_K**2].reshape(n, 2, LOCAL_K, LOCAL_K)
    np.testing.assert_array_equal(grid, local_map(sim))


def test_global_state_by_hand(moved_sim):
    sim = moved_sim
    n = sim.n_uavs
    s = global_state(sim)
    assert s.shape == (state_size(n),) == (5 * n + 2,)
    state = sim.network_state()
    np.testing.assert_allclose(s[: 3 * n], observe(sim, "position").reshape(-1), atol=1e-6)
    np.testing.assert_allclose(s[3 * n : 4 * n], np.minimum(state.uav_served / sim.m_total, 1), atol=1e-6)
    assert s[-1] == pytest.approx(state.uav_served.sum() / sim.n_targets)
    assert s[-2] == pytest.approx(sim.battery / sim.config.uav.battery_steps)


def test_pettingzoo_state_has_its_space_shape():
    env = UAVBSParallelEnv(observation="local", overrides={"uav.battery_steps": 5})
    env.reset(seed=3)
    s = env.state()
    assert env.state_space.shape == s.shape == (5 * env.sim.n_uavs + 2,)
    assert env.state_space.contains(s)
    obs, *_ = env.step({a: 0 for a in env.agents})
    assert env.observation_space("uav_0").contains(obs["uav_0"])


# -- MAPPO ---------------------------------------------------------------------------------------
FAST = {"hidden": 16, "update_epochs": 2, "minibatches": 2}


def _train(episodes: int, seed: int = 0, **params):
    agent = registry.make_direct("mappo", small_sim(), {**FAST, **params}, seed)
    agent.plan(4)
    records = []
    agent.learn(episodes, records.append)
    return agent, records


def _weights(agent) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in [*agent.actor.parameters(), *agent.critic.parameters()]]


def test_mappo_is_deterministic_per_seed_on_cpu():
    a, ra = _train(2, seed=5)
    b, rb = _train(2, seed=5)
    for x, y in zip(_weights(a), _weights(b)):
        np.testing.assert_array_equal(x, y)
    assert [r.system_reward for r in ra] == [r.system_reward for r in rb]
    c, _ = _train(2, seed=6)
    assert any(not np.array_equal(x, y) for x, y in zip(_weights(a), _weights(c)))


def test_mappo_resume_equals_an_uninterrupted_run(tmp_path):
    full, rec_full = _train(4, seed=2)
    part, rec_part = _train(2, seed=2)
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make_direct("mappo", small_sim(), FAST, 2)
    resumed.plan(4)
    resumed.restore(tmp_path / "ckpt")
    rec_rest = []
    resumed.learn(4, rec_rest.append)
    assert [r.episode for r in rec_rest] == [3, 4]
    assert [r.system_reward for r in rec_part + rec_rest] == [r.system_reward for r in rec_full]
    assert rec_rest[-1].env_steps == rec_full[-1].env_steps
    for x, y in zip(_weights(full), _weights(resumed)):
        np.testing.assert_array_equal(x, y)
    # the files hold tensors and plain containers only: they load with weights_only=True
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)


def test_mappo_saves_and_loads_the_greedy_actor(tmp_path):
    agent, _ = _train(1, seed=1)
    sim = agent.simulator
    run_episode(agent, sim, seed=7)
    first = sim.stats.system_return
    agent.save(tmp_path / "agent.pt")
    other = registry.make_direct("mappo", small_sim(), FAST, 9)
    other.load(tmp_path / "agent.pt")
    run_episode(other, other.simulator, seed=7)
    assert other.simulator.stats.system_return == first
    wrong = registry.make_direct("mappo", small_sim(), {**FAST, "observation": "rich"}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        wrong.load(tmp_path / "agent.pt")


@pytest.mark.parametrize(
    "params, field",
    [({"gamma": 1.5}, "gamma"), ({"reward": "mine"}, "reward"), ({"device": "tpu"}, "device")],
)
def test_mappo_bad_hyperparameters_name_the_field(params, field):
    with pytest.raises(ConfigError, match=f"agents.mappo.{field}"):
        registry.make_direct("mappo", small_sim(), params, 0)


# -- the coarse tabular agent --------------------------------------------------------------------
def test_coarse_tabular_learns_on_coarse_cells_and_flies_on_the_task_grid(tmp_path):
    sim = small_sim(steps=40)
    agent = registry.make_direct("tabular_coarse", sim, {}, 0)
    assert agent.coarse.grid.cell_m == 200.0 and sim.grid.cell_m == 20.0
    assert agent.learner.params["decay"] == 0.98
    assert agent.coarse.n_uavs == sim.n_uavs and agent.coarse.config.uav.battery_steps == 40
    # the coarse start is the fine deployment's start, moved to a coarse node of the same area
    fine, coarse = sim.positions_m(sim.fixed_start), agent.coarse.positions_m(agent.coarse.fixed_start)
    assert np.all(np.hypot(*(coarse - fine)[:, :2].T) <= 200.0)
    records = []
    agent.learn(3, records.append)
    assert [r.episode for r in records] == [1, 2, 3]
    run_episode(agent, sim, seed=1)
    for n in range(sim.n_uavs):  # every target is a node of the UAV's own area on the task grid
        assert sim.masks.allowed(n, *agent.targets[n, :2])
    agent.save(tmp_path / "agent.npz")
    other = registry.make_direct("tabular_coarse", small_sim(steps=40), {}, 0)
    other.load(tmp_path / "agent.npz")
    np.testing.assert_array_equal(other.learner.q, agent.learner.q)
    assert registry.make_direct("tabular_50m", small_sim(steps=40), {}, 0).coarse.grid.cell_m == 50.0
    assert registry.make_direct("tabular_100m", small_sim(steps=40), {}, 0).learner.params["decay"] == 0.999
    with pytest.raises(ConfigError, match="agents.tabular_coarse.cell_m"):
        registry.make_direct("tabular_coarse", sim, {"cell_m": 5.0}, 0)


# -- tuning --------------------------------------------------------------------------------------
def test_a_tiny_study_runs_prunes_and_resumes(tmp_path):
    import optuna
    from uavrl.experiments.tune import objective_factory

    cfg = small_sim().config
    objective = objective_factory(
        "mappo", lambda seed: cfg, [0], [0], 2, 1, 2, {"hidden": 8, "update_epochs": 1}
    )
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    study = optuna.create_study(
        storage=storage,
        study_name="s",
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=0),
        pruner=optuna.pruners.MedianPruner(),
    )
    study.optimize(objective, n_trials=2)
    again = optuna.load_study(study_name="s", storage=storage)
    assert len(again.trials) == 2
    assert all(0.0 <= t.value <= 1.0 for t in again.trials if t.value is not None)
    assert all(len(t.intermediate_values) >= 1 for t in again.trials)


def test_a_warm_started_learner_is_tuned_from_the_centres(monkeypatch):
    import optuna
    from uavrl.agents.centre_start import CentreApproach
    from uavrl.experiments.tune import SEARCH_SPACES, objective_factory

    assert SEARCH_SPACES["ppo_from_centres"] is SEARCH_SPACES["ppo"]
    begun = []
    original = CentreApproach.begin

    def counting(self, sim):
        begun.append(sim.stats.steps)
        original(self, sim)

    monkeypatch.setattr(CentreApproach, "begin", counting)
    cfg = small_sim(steps=100).config
    objective = objective_factory("ppo_from_centres", lambda seed: cfg, [0], [0], 1, 1, 1, {"n_steps": 64})
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=0))
    study.optimize(objective, n_trials=1)
    assert 0.0 <= study.trials[0].value <= 1.0
    # the trial trained from the centres (the VecEnv's start phase) and was scored from them
    # (evaluation begins the approach at reset_episode and again at the first act): every begin
    # at the start of an episode
    assert len(begun) >= 3 and set(begun) == {0}


def test_cem_placement_is_tuned_over_its_own_parameters_each_within_range():
    import optuna
    from uavrl.agents import registry
    from uavrl.experiments.tune import SEARCH_SPACES, objective_factory

    space = SEARCH_SPACES["cem_placement"]
    checks = registry.get("cem_placement").param_checks
    for seed in range(20):  # every sampled set is one the agent accepts
        params = space(optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed)).ask())
        assert set(params) <= set(checks)
        registry.make_direct("cem_placement", small_sim(), params, 0)
    cfg = small_sim(steps=30).config
    objective = objective_factory("cem_placement", lambda seed: cfg, [0], [0], 30, 1, 2, {})
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=0))
    study.optimize(objective, n_trials=2)
    assert all(0.0 <= t.value <= 1.0 for t in study.trials)


def test_a_per_episode_task_is_tuned_on_its_pool_and_scored_on_validation_layouts():
    """generalize-v1 (a new layout every episode): the pool is its training layouts less the
    validation ones, which are scored; its held-out layouts appear in neither."""
    from uavrl.experiments.tune import VALIDATION_LAYOUTS, training_target

    from uavrl.tasks.registry import get_task

    task = get_task("generalize-v1")
    train = list(task.train_layouts)
    _, _, scored, pool = training_target("generalize-v1", "paper", None)
    assert scored == train[-VALIDATION_LAYOUTS:]
    assert sorted(pool + scored) == sorted(train) and not set(pool) & set(scored)
    assert not set(pool + scored) & set(task.eval_layouts)
    _, _, scored, pool = training_target("generalize-v1", "paper", [train[0]])
    assert scored == [train[0]] and pool == train[1:]
    with pytest.raises(ConfigError, match="--layouts"):
        training_target("generalize-v1", "paper", train)  # no pool left
    with pytest.raises(ConfigError, match="--layouts"):
        training_target("generalize-v1", "paper", [task.eval_layouts[0]])  # a held-out layout
    assert training_target("paper-v1", "paper", None)[3] is None  # per-layout: no pool


def test_a_per_episode_trial_trains_on_the_pool_only(monkeypatch):
    from uavrl.experiments import tune

    from uavrl.tasks.layouts import LayoutPerEpisode
    from uavrl.tasks.registry import get_task

    task = get_task("generalize-v1")  # its layouts all have the task's UAV count
    cfg = task.config(0).with_overrides({"uav.battery_steps": 6})
    pool, scored = list(task.train_layouts[:2]), [task.train_layouts[2]]
    seen: list[int] = []
    load = LayoutPerEpisode.load_layout

    def spy(self, layout):
        seen.append(int(layout))
        return load(self, layout)

    monkeypatch.setattr(LayoutPerEpisode, "load_layout", spy)
    objective = tune.objective_factory(
        "mappo", lambda seed: cfg, scored, [0], 2, 1, 1, {"hidden": 8, "update_epochs": 1}, pool=pool
    )
    import optuna

    value = objective(
        optuna.trial.FixedTrial(
            {
                "observation": "rich",
                "learning_rate": 1e-3,
                "gamma": 0.9,
                "ent_coef": 0.01,
                "update_epochs": 4,
                "hidden": 64,
                "reward": "team",
            }
        )
    )
    assert 0.0 <= value <= 1.0
    assert seen and set(seen) <= set(pool)  # trained on the pool, never on the scored layout


# -- time to score -------------------------------------------------------------------------------
def test_time_to_score_is_the_first_evaluation_at_the_baseline():
    from pathlib import Path

    from uavrl.experiments.summary import RunResult, time_to_score, time_to_score_rows

    def run(agent, seed, coverage, curve=None):
        r = RunResult(Path("."), "paper", agent, seed, True, {"eval_coverage": coverage})
        if curve is not None:
            r.eval_curve = {k: np.asarray(v, dtype=float) for k, v in curve.items()}
        return r

    curve = {
        "episode": [10, 20, 30],
        "coverage": [0.5, 0.84, 0.9],
        "env_steps": [3000, 6000, 9000],
        "wall_time_s": [1.0, 2.5, 4.0],
    }
    learner = run("mappo", 0, 0.9, curve)
    assert time_to_score(learner, 0.84) == {"episode": 20.0, "env_steps": 6000.0, "wall_time_s": 2.5}
    assert math.isnan(time_to_score(learner, 0.95)["episode"])
    rows = time_to_score_rows([learner, run("mec_hover", 0, 0.85), run("mec_hover", 1, 0.80)])
    assert [(r["agent"], r["target"], r["episode"]) for r in rows] == [("mappo", 0.85, 30.0)]


@pytest.mark.parametrize(
    "name",
    [
        "ppo_tuned",
        "dqn_tuned",
        "ppo_tuned_generalize",
        "ppo_tuned_disaster",
        "ppo_from_centres",
        "dqn_from_centres",
        "ppo_from_centres_generalize",
        "ppo_from_centres_voice",
        "mappo_batch_tuned_voice",
    ],
)
def test_the_shipped_tuned_config_states_its_budget_and_is_what_the_tuned_agent_uses(name):
    from pathlib import Path

    import yaml

    source = getattr(registry.get(name), "tuned_config", name)  # the warm-started ones reuse a study
    path = Path(__file__).resolve().parents[1] / "agents" / "configs" / f"{source}.yaml"
    text = path.read_text()
    for words in ("Budget per trial", "Trials:", "Date:", "Command: uavrl tune", "training layouts"):
        assert words in text
    agent = registry.make_direct(name, small_sim(steps=5), {}, 0)
    hyperparameters = yaml.safe_load(text)
    hyperparameters.pop("variant", None)  # what names the configuration, not a hyperparameter
    assert hyperparameters
    for key, value in hyperparameters.items():
        assert agent.params[key] == value


def test_the_local_map_is_the_same_on_both_backends(moved_sim):
    cfg = moved_sim.config
    ref = Simulator(scenario=moved_sim.scenario, backend="reference", record_trajectory=False)
    ref.reset(seed=0)
    ref.set_positions(moved_sim.positions)
    np.testing.assert_array_equal(local_map(ref), local_map(moved_sim))
    a, b = global_state(ref), global_state(moved_sim)
    np.testing.assert_allclose(np.delete(a, -2), np.delete(b, -2), atol=1e-6)  # all but the battery
    assert a[-2] == 1.0 and b[-2] == pytest.approx(moved_sim.battery / cfg.uav.battery_steps)


# -- MAPPO on the batched simulator -------------------------------------------------------------
def test_mappo_trains_on_b_copies_at_once():
    agent, records = _train(5, seed=3, n_envs=3, observation="position")
    assert agent.batch.n_envs == 3
    steps = agent.simulator.config.uav.battery_steps
    # the budget is exact (episodes past it are held, see agents/base.py); env_steps: the records'
    assert [r.episode for r in records] == [1, 2, 3, 4, 5]
    assert agent.env_steps == sum(r.steps for r in records) == records[-1].env_steps
    assert all(1 <= r.steps <= steps and 0.0 <= r.coverage_final <= 1.0 for r in records)
    again, records2 = _train(5, seed=3, n_envs=3, observation="position")
    assert [r.system_reward for r in records] == [r.system_reward for r in records2]
    for x, y in zip(_weights(agent), _weights(again)):
        np.testing.assert_array_equal(x, y)
    fresh = registry.make_direct("mappo", small_sim(), {**FAST, "n_envs": 3, "observation": "position"}, 3)
    assert any(not np.array_equal(x, y) for x, y in zip(_weights(agent), _weights(fresh)))


def test_mappo_on_a_layout_pool_trains_on_every_layout_of_the_pool():
    """A per-episode task: copy b of the batch holds pool layout b mod P, each a deployment of that
    layout (its own UEs); with fewer copies than layouts each copy draws a layout per episode."""
    from uavrl.tasks.layouts import LayoutPerEpisode
    from uavrl.tasks.registry import get_task

    task = get_task("generalize-v1")
    cfg = task.config(0).with_overrides({"uav.battery_steps": 6})
    pool = list(task.train_layouts[:3])
    sim = LayoutPerEpisode(cfg, pool)
    agent = registry.make_direct("mappo", sim, {**FAST, "n_envs": 6, "observation": "rich"}, 0)
    batch = agent.batch
    for b, member in enumerate(batch.simulators):
        expected = sim.deployment_of(pool[b % 3])
        np.testing.assert_array_equal(member.deployment.scenario.users_xy_m, expected.scenario.users_xy_m)
    # the layouts differ (else the check above could not tell them apart) and copies share a model
    assert not np.array_equal(
        batch.simulators[0].deployment.scenario.users_xy_m, batch.simulators[1].deployment.scenario.users_xy_m
    )
    assert batch.simulators[0].backend.model is batch.simulators[3].backend.model
    agent.plan(6)
    records = []
    agent.learn(6, records.append)
    assert len(records) == 6 and all(0.0 <= r.coverage_final <= 1.0 for r in records)
    from uavrl.engine.batched import BatchedSimulator, training_batches

    # fewer copies than the pool's layouts: each copy draws a layout at every reset (the lone
    # simulator's rule) instead of keeping one, and the batch says so and what it played
    small = registry.make_direct("mappo", LayoutPerEpisode(cfg, pool), {**FAST, "n_envs": 2}, 0)
    assert small.batch.layout_mode == "per_episode" and all(not m.one_layout for m in small.batch.simulators)
    fewer = LayoutPerEpisode(cfg, pool)
    per = BatchedSimulator.for_training(fewer, 2)
    per.reset(seed=3)
    drawn = [m.layout for m in per.simulators]
    for _ in range(40):  # enough steps for several episodes of each copy
        per.step(np.zeros((2, per.n_uavs), dtype=np.int64))
    (only,) = training_batches(fewer)
    assert only["copies"] == 2 and only["layouts"] == "per_episode"
    assert set(drawn) <= set(only["played"]) <= set(pool)
    assert training_batches(sim)[0] == {"copies": 6, "layouts": "fixed", "played": sorted(set(pool))}
    one = registry.make_direct("mappo", sim, {**FAST, "n_envs": 1}, 0)  # the lone simulator draws per episode
    assert one.batch is None
    twice = BatchedSimulator.for_training(
        LayoutPerEpisode(cfg, [pool[0], pool[0]]), 2
    )  # a layout listed twice
    a, b = twice.simulators
    assert a is not b and a.backend.state is not b.backend.state and a.backend.model is b.backend.model
    mixed = LayoutPerEpisode(cfg, [pool[0], 101])  # layout 101 has another UAV count
    assert mixed.deployment_of(101).n_uavs != mixed.n_uavs
    with pytest.raises(ConfigError, match="layouts"):
        BatchedSimulator.for_training(mixed, 2)


@pytest.mark.parametrize("start_mode", ["fixed", "random"])
def test_mappo_on_b_copies_resumes_as_the_uninterrupted_run(tmp_path, start_mode):
    """The B copies stop mid-episode at a checkpoint; the resumed run continues them exactly."""
    params = {**FAST, "n_envs": 2, "observation": "rich"}

    def make():
        return registry.make_direct("mappo", small_sim(steps=7, **{"uav.start_mode": start_mode}), params, 4)

    full = make()
    full.plan(8)
    rec_full = []
    full.learn(8, rec_full.append)
    part = make()
    part.plan(8)
    rec_part = []
    part.learn(3, rec_part.append)  # stops after a rollout: the copies have restarted their episodes
    part.checkpoint(tmp_path / "ckpt")
    resumed = make()
    resumed.plan(8)
    resumed.restore(tmp_path / "ckpt")
    rec_rest = []
    resumed.learn(8, rec_rest.append)
    assert [r.system_reward for r in rec_part + rec_rest] == [r.system_reward for r in rec_full]
    for x, y in zip(_weights(full), _weights(resumed)):
        np.testing.assert_array_equal(x, y)
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)


def test_mappo_masked_gae_equals_the_definition_per_episode():
    """A_t = sum_l (gamma lambda)^l delta_{t+l} within t's episode (brute force)."""
    agent = registry.make_direct("mappo", small_sim(), {**FAST, "gamma": 0.9, "gae_lambda": 0.8}, 0)
    g = torch.Generator().manual_seed(0)
    t_len, b, n = 7, 3, 2
    rewards, values, next_values = (torch.rand(t_len, b, n, generator=g) for _ in range(3))
    done = torch.zeros(t_len, b, 1, dtype=torch.bool)
    done[2, 0] = done[6, 1] = done[3, 2] = done[4, 2] = True
    got = agent._gae_masked(rewards, values, next_values, done)
    delta = rewards + 0.9 * next_values - values
    want = torch.zeros_like(rewards)
    for j in range(b):
        for t in range(t_len):
            acc, w = torch.zeros(n), 1.0
            for s in range(t, t_len):
                acc = acc + w * delta[s, j]
                if done[s, j, 0]:
                    break
                w *= 0.9 * 0.8
            want[t, j] = acc
    torch.testing.assert_close(got, want)


def test_a_study_keeps_its_budget_and_resuming_draws_new_trials(tmp_path, capsys):
    """uavrl tune: a resuming command with another budget is refused (one line, nothing recorded),
    resuming draws trials not tried yet, the shipped header states the stored budget, and bad
    paths are refused before any trial runs."""
    from uavrl.experiments.cli import main

    study = tmp_path / "study"

    def tune(episodes="1", seeds="0", evals="1", *more):
        return main(
            ["tune", "--agent", "ppo", "--preset", "paper", "--rungs", "1", "--study-dir", str(study)]
            + ["--episodes", episodes, "--seeds", seeds, "--eval-episodes", evals, *more]
        )

    assert tune("1", "0", "1", "--trials", "2") == 0
    assert tune("1", "0", "1", "--trials", "3") == 0
    lines = (study / "trials.csv").read_text().splitlines()
    rows = [line.split(",")[4:] for line in lines[1:]]  # the parameters of each trial
    assert len(rows) == 3 and len({tuple(r) for r in rows}) == 3  # no draw repeated on resuming
    commands = (study / "command.txt").read_text()
    for flag, budget in (
        ("--episodes", ("2", "0", "1")),
        ("--seeds", ("1", "1", "1")),
        ("--eval-episodes", ("1", "0", "2")),
    ):
        capsys.readouterr()
        assert tune(*budget, "--trials", "3") == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and flag in err and "this study's" in err
    assert (study / "command.txt").read_text() == commands  # refused commands are not recorded
    before = (study / "study.db").read_bytes()
    for bad in (
        ["--ship", str(tmp_path)],
        ["--storage", "not a url"],
        ["--timeout", "0"],
        ["--layouts", "0,0"],
    ):
        assert tune("1", "0", "1", "--trials", "9", *bad) == 2
    assert (study / "study.db").read_bytes() == before  # no trial ran
    ship = tmp_path / "out" / "ppo.yaml"
    assert tune("1", "0", "1", "--trials", "3", "--ship", str(ship)) == 0
    header = ship.read_text()
    assert "on preset 'paper' (layouts [0] only)" in header
    assert "Budget per trial: 1 training episodes x 1 layout(s) x 1 seed(s) [0]" in header
    assert "Trials: 3 " in header and header.count("# Command: uavrl tune") == 3


def test_tune_refuses_what_it_cannot_state_truly(tmp_path, capsys):
    """A study holding trials but no stored budget (from before budgets were kept) is refused, as
    is a sampler seed numpy cannot take; a storage password is masked even with no user name."""
    import optuna
    from uavrl.experiments.cli import main
    from uavrl.experiments.tune import _recorded

    study = tmp_path / "old"
    study.mkdir()
    old = optuna.create_study(study_name="ppo-paper", storage=f"sqlite:///{study / 'study.db'}")
    old.add_trial(optuna.trial.create_trial(value=0.5))
    base = ["tune", "--agent", "ppo", "--episodes", "1", "--rungs", "1", "--trials", "2"]
    assert main([*base, "--study-dir", str(study)]) == 2
    assert "--study-dir" in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:  # refused by the flag's own range, as argparse does
        main([*base, "--study-dir", str(tmp_path / "new"), "--sampler-seed", str(2**32)])
    assert refused.value.code == 2
    assert "--sampler-seed" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
    bad_db = "sqlite:////proc/no-such/study.db"  # parses, cannot open
    assert main([*base, "--study-dir", str(tmp_path / "new"), "--storage", bad_db]) == 2
    assert "--storage" in capsys.readouterr().err and not (tmp_path / "new").exists()
    assert "secret" not in _recorded(["--storage", "postgresql://:secret@host/db"])
    assert "secret" not in _recorded(["--storage", "postgresql://u:secret@host/db"])
