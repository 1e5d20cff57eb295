"""The ``ego`` observation against its numpy twin and its bounds on every task, and the batched
PPO: done-masked GAE by brute force, determinism, exact resume, files without pickles, a policy
that acts on another number of UAVs, one-line errors for bad hyperparameters."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.ppo_batch import masked_gae

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.ego import EGO_FEATURES, EGO_HEAD, EGO_K, ego_observation, ego_reference
from uavrl.engine.observation import FEATURES, observation_bounds, observe, target_service
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import get_task, make_simulator, tasks

FAST = {"n_envs": 3, "rollout_steps": 5, "hidden": 8, "update_epochs": 2, "minibatches": 2}


def small_sim(steps: int = 12, seed: int = 0, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160, **over})
    return Simulator(cfg, seed, record_trajectory=False)


@pytest.mark.parametrize("task", sorted(tasks()))
def test_ego_stays_in_its_space_and_equals_numpy_over_a_whole_episode(task):
    sim = make_simulator(task, seed=0)
    low, high = observation_bounds("ego")
    rng = np.random.default_rng(1)
    sim.reset(seed=3)
    step = 0
    while True:
        obs = observe(sim, "ego")
        assert obs.shape == (sim.n_uavs, FEATURES["ego"]) and obs.dtype == np.float32
        assert np.isfinite(obs).all() and obs.min() >= low and obs.max() <= high, (task, step)
        if step % 40 == 0:
            np.testing.assert_allclose(
                obs, ego_reference(sim, *target_service(sim)), atol=1e-6, err_msg=f"{task} step {step}"
            )
        if sim.done:
            break
        sim.step(rng.integers(0, 7, sim.n_uavs))
        step += 1
    assert step == sim.stats.steps > 0


@pytest.mark.parametrize("method", ["birch", "region"])
def test_the_ego_map_counts_by_a_loop_over_the_ues(method):
    """Cell (i, j) of channel 0 counts the UAV's own unserved UEs (every unserved UE with
    ``nearest`` association, the ``region`` ablation's), channel 1 UEs others serve."""
    sim = small_sim(steps=40, **{"clustering.method": method})
    assert sim.deployment.association == ("cluster" if method == "birch" else "nearest")
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        sim.step(rng.integers(0, 7, sim.n_uavs))
    obs = ego_observation(sim)
    owner, served = target_service(sim)
    dep, half = sim.deployment, sim.config.uav.coverage_m
    cell = 2 * half / EGO_K
    for a in range(sim.n_uavs):
        want = np.zeros((2, EGO_K, EGO_K))
        x, y = sim.positions_m()[a, :2]
        for t, (tx, ty) in enumerate(dep.targets_xy_m):
            i = min(max(int(np.floor((tx - x + half) / cell)), 0), EGO_K - 1)
            j = min(max(int(np.floor((ty - y + half) / cell)), 0), EGO_K - 1)
            if served[t] and owner[t] != a:
                want[1, i, j] += 1
            elif not served[t] and (dep.association == "nearest" or dep.target_owner[t] == a):
                want[0, i, j] += 1
        want = np.minimum(want / max(dep.m_total[a], 1.0), 1.0)
        got = obs[a, EGO_HEAD:].reshape(2, EGO_K, EGO_K)
        np.testing.assert_allclose(got, want, atol=1e-6)
        assert obs[a, 3] == pytest.approx(min(sim.served[a] / max(dep.m_total[a], 1), 1.0), abs=1e-6)
        assert obs[a, 5] == pytest.approx(sim.battery / sim.battery_capacity, abs=1e-6)


def test_batched_ego_equals_each_simulator_alone():
    batch = BatchedSimulator.layouts([0, 1, 2], small_sim().config)
    batch.reset(seed=5)
    rng = np.random.default_rng(2)
    for _ in range(9):
        batch.step(rng.integers(0, 7, (batch.n_envs, batch.n_uavs)))
    got = batch.observations("ego")
    batch.sync_rows()
    for b, sim in enumerate(batch.simulators):
        n = sim.n_uavs
        np.testing.assert_array_equal(got[b, :n], ego_observation(sim))
        np.testing.assert_allclose(got[b, :n], ego_reference(sim, *target_service(sim)), atol=1e-6)
        assert not got[b, n:].any()


def test_masked_gae_equals_the_definition_per_episode():
    """A_t = sum_l (gamma lambda)^l delta_{t+l}, stopped at t's episode end (brute force)."""
    g = torch.Generator().manual_seed(0)
    t_len, b, n = 7, 3, 2
    rewards, values = torch.rand(t_len, b, n, generator=g), torch.rand(t_len, b, n, generator=g)
    last = torch.rand(b, n, generator=g)
    dones = torch.zeros(t_len, b, n)
    dones[2, 0] = dones[6, 1] = dones[3, 2] = dones[4, 2] = 1.0
    got = masked_gae(rewards, values, last, dones, 0.9, 0.8)
    nxt = torch.cat([values[1:], last[None]])
    delta = rewards + 0.9 * nxt * (1 - dones) - values
    want = torch.zeros_like(rewards)
    for j in range(b):
        for k in range(n):
            for t in range(t_len):
                acc, w = 0.0, 1.0
                for s in range(t, t_len):
                    acc += w * float(delta[s, j, k])
                    if dones[s, j, k]:
                        break
                    w *= 0.9 * 0.8
                want[t, j, k] = acc
    torch.testing.assert_close(got, want)


def test_fast_tanh_is_tanh_and_its_gradient_is_one_minus_tanh_squared():
    """Against float64 math.tanh and the closed-form derivative 1 - tanh(x)^2."""
    import math

    from uavrl.agents.mappo import FastTanh

    xs = [-20.0, -3.5, -1.0, -1e-3, 0.0, 1e-4, 0.25, 0.9, 2.0, 7.5, 30.0]
    x = torch.tensor(xs, dtype=torch.float32, requires_grad=True)
    y = FastTanh()(x)
    y.backward(torch.ones_like(y))
    want = torch.tensor([math.tanh(v) for v in xs])
    torch.testing.assert_close(y.detach(), want, atol=3e-7, rtol=0)
    torch.testing.assert_close(x.grad, torch.tensor([1 - math.tanh(v) ** 2 for v in xs]), atol=1e-6, rtol=0)


def _weights(agent) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in [*agent.actor.parameters(), *agent.critic.parameters()]]


@pytest.mark.parametrize("critic", ["local", "central"])
def test_ppo_batch_is_deterministic_per_seed(critic):
    runs = []
    for _ in range(2):
        agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "critic": critic}, 7)
        records = []
        agent.learn(4, records.append)
        runs.append((_weights(agent), [r.system_reward for r in records], agent.env_steps))
    for a, b in zip(runs[0][0], runs[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert runs[0][1:] == runs[1][1:] and runs[0][2] > 0


@pytest.mark.parametrize("pipeline", [False, True])
def test_ppo_batch_resume_equals_an_uninterrupted_run(tmp_path, pipeline):
    """Pipelined too: its checkpoint carries the rollout collected beside the last update."""
    params = {**FAST, "pipeline": pipeline}
    whole = registry.make_direct("mappo_batch", small_sim(steps=7), params, 2)
    whole.learn(6)
    part = registry.make_direct("mappo_batch", small_sim(steps=7), params, 2)
    part.learn(3)
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make_direct("mappo_batch", small_sim(steps=7), params, 2)
    resumed.restore(tmp_path / "ckpt")
    resumed.learn(6)
    assert (resumed.episode, resumed.env_steps, resumed.updates) == (
        whole.episode,
        whole.env_steps,
        whole.updates,
    )
    for a, b in zip(_weights(whole), _weights(resumed), strict=True):
        np.testing.assert_array_equal(a, b)
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)  # tensors only


def test_a_saved_policy_acts_on_another_number_of_uavs(tmp_path):
    agent = registry.make_direct("ppo_batch", small_sim(), FAST, 0)
    agent.learn(3)
    agent.save(tmp_path / "agent.pt")
    torch.load(tmp_path / "agent.pt", weights_only=True)
    other_sim = small_sim(seed=2)  # this layout's clustering needs 9 UAVs, layout 0's 7
    assert (other_sim.n_uavs, agent.simulator.n_uavs) == (9, 7)
    other = registry.make_direct("ppo_batch", other_sim, FAST, 9)
    other.load(tmp_path / "agent.pt")
    other_sim.reset(seed=0)
    obs = other.observe(other_sim)
    assert obs.shape == (9, EGO_FEATURES)
    action = other.act(obs, other_sim)
    assert action.shape == (9,) and action.dtype == np.int64
    with torch.no_grad():
        want = agent.actor(torch.as_tensor(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(action, want)
    wrong = registry.make_direct("ppo_batch", small_sim(), {**FAST, "hidden": 16}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        wrong.load(tmp_path / "agent.pt")


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"hidden": 0}, "hidden"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"gamma": 1.5}, "gamma"),
        ({"rollout_steps": 0}, "rollout_steps"),
        ({"n_envs": 2.5}, "n_envs"),
        ({"critic": "global"}, "critic"),
        ({"anneal_lr": "yes"}, "anneal_lr"),
        ({"clip_coef": -1}, "clip_coef"),
        ({"torch_threads": 0}, "torch_threads"),
        ({"no_such": 1}, "no_such"),
    ],
)
def test_bad_hyperparameters_name_the_field_in_one_line(params, field):
    with pytest.raises(ConfigError, match=f"agents.ppo_batch.{field}") as err:
        registry.make_direct("ppo_batch", small_sim(), params, 0)
    assert "\n" not in str(err.value)


def test_every_hyperparameter_has_a_check():
    for name in ("ppo_batch", "mappo_batch"):
        factory = registry.get(name)
        assert set(factory.defaults) == set(factory.param_checks), name


def test_time_to_score_is_the_first_evaluation_at_the_circle_centres_mean():
    from uavrl.experiments.learner_results import summarise

    from uavrl.tasks.registry import get_task

    def curve(*means):
        return [
            {"episodes": 10 * (i + 1), "uav_transitions": 100 * (i + 1), "train_seconds": i, "mean": m}
            for i, m in enumerate(means)
        ]

    runs = [
        {
            "seed": 0,
            "curve": curve(0.1, 0.5, 0.7, 0.6),
            "agent": {1: 0.6, 2: 0.8},
            "circle": {1: 0.5, 2: 0.6},
        },
        {"seed": 1, "curve": curve(0.1, 0.2), "agent": {1: 0.4, 2: 0.5}, "circle": {1: 0.5, 2: 0.6}},
    ]
    out = summarise(get_task("paper-voice-v1"), runs)
    assert out["time_to_score"][0]["first"]["episodes"] == 30  # 0.7 is the first >= (0.5 + 0.6) / 2
    assert out["time_to_score"][1]["first"] is None
    assert out["paired"]["n"] == 4 and out["paired"]["wins"] == 2
    assert out["paired"]["mean"] == pytest.approx((0.1 + 0.2 - 0.1 - 0.1) / 4)


def test_evaluate_task_scores_layouts_with_another_number_of_uavs(tmp_path, capsys):
    """A ppo_batch run of paper-voice's training layout 0 is scored on evaluation layouts whose
    clustering needs other numbers of UAVs (an agent shaped for its UAVs skips those)."""
    from uavrl.experiments.board.references import single_layout_sim
    from uavrl.experiments.cli import main

    from uavrl.tasks.registry import get_task

    task = get_task("paper-voice-v1")
    run = tmp_path / "run"
    params = ["-p", "n_envs=2", "-p", "rollout_steps=4", "-p", "hidden=8", "-p", "update_epochs=1"]
    argv = ["train", "--task", "paper-voice", "--agent", "ppo_batch", "--episodes", "1", *params]
    assert main([*argv, "--eval-episodes", "1", "--out", str(run), "--no-summary"]) == 0
    trained = single_layout_sim(task, task.train_layouts[0]).n_uavs
    sizes = {layout: single_layout_sim(task, layout).n_uavs for layout in task.eval_layouts[:4]}
    assert any(n != trained for n in sizes.values()), (trained, sizes)
    capsys.readouterr()
    assert main(["evaluate", str(run), "--task", "paper-voice-v1", "--layouts", "4", "--no-planner"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("task paper-voice-v1 (coverage_final): 4 of 4 held-out")
    assert "skipped:" not in out


def test_the_centre_start_flies_the_larger_offset_first_and_leaves_the_inside_to_the_network():
    from uavrl.agents.ppo_batch import ActorRules

    from uavrl.engine.simulator import N_ACTIONS
    from uavrl.world.grid import BACK, FRONT, LEFT, RIGHT

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(EGO_FEATURES, N_ACTIONS))
    actor = ActorRules(net, 0.5)
    obs = torch.zeros((5, EGO_FEATURES))
    obs[:, :2] = torch.tensor([[0.9, 0.1], [-0.7, 0.2], [0.1, 0.8], [-0.3, -0.6], [0.3, 0.3]])
    obs[:, 2:] = torch.rand((5, EGO_FEATURES - 2))
    with torch.no_grad():
        logits = actor(obs)
        plain = net(obs)
    # +x of the centre -> LEFT (-x); -x -> RIGHT; +y -> BACK (-y); -y -> FRONT; |0.3, 0.3| < 0.5 -> the net
    assert logits[:4].argmax(1).tolist() == [LEFT, RIGHT, BACK, FRONT]
    probs = torch.softmax(logits[:4], 1)
    assert torch.allclose(probs.max(1).values, torch.ones(4))
    torch.testing.assert_close(logits[4], torch.log_softmax(plain[4], 0))
    assert [a.shape for a in actor.state_dict().values()] == [a.shape for a in net.state_dict().values()]


def test_a_centre_start_policy_moves_every_uav_outside_the_disc_towards_its_area_centre():
    sim = small_sim(steps=30)
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "centre_radius": 0.4}, 0)
    sim.reset(seed=0)
    dep = sim.deployment
    radius = np.maximum(dep.area_radius_m, sim.grid.cell_m)
    checked = 0
    for _ in range(30):
        if sim.done:
            break
        xy = sim.positions_m()[:, :2]
        off = np.clip((xy - dep.area_xy_m) / radius[:, None], -1, 1)
        action = agent.act(agent.observe(sim), sim)
        for n in np.flatnonzero(np.hypot(off[:, 0], off[:, 1]) > 0.4 + 1e-6):
            ox, oy = off[n]
            want = (2 if ox > 0 else 3) if abs(ox) >= abs(oy) else (1 if oy > 0 else 0)
            assert action[n] == want
            checked += 1
        sim.step(action)
    assert checked > 0


def test_the_reward_offset_is_added_to_every_training_reward():
    runs = []
    for offset in (0.0, 1.0):
        params = {**FAST, "rollout_steps": 12, "reward_offset": offset}
        agent = registry.make_direct("ppo_batch", small_sim(), params, 3)
        agent.learn(1)  # one rollout of the 3 copies' whole 12-step episodes, before any update
        runs.append(agent.buf["rewards"].clone())
    assert agent.updates == 1
    torch.testing.assert_close(runs[1], runs[0] + 1.0)
    assert float(runs[0].max()) <= 0.0  # the paper's r_n = min(1, M_n / M_total_n) - 1


def test_learner_results_pairs_against_the_baseline_it_was_given():
    from uavrl.experiments.learner_results import summarise

    from uavrl.tasks.registry import get_task

    curve = [{"episodes": 10, "uav_transitions": 100, "train_seconds": 1.0, "mean": 0.45}]
    runs = [
        {
            "seed": 0,
            "curve": curve,
            "agent": {1: 0.5, 2: 0.4},
            "circle": {1: 0.3, 2: 0.3},
            "baseline": {1: 0.45, 2: 0.42},
        }
    ]
    out = summarise(get_task("disaster-v1"), runs)
    assert out["paired"]["mean"] == pytest.approx((0.05 - 0.02) / 2)
    assert out["paired"]["wins"] == 1
    assert out["paired_circle"]["mean"] == pytest.approx(0.15)
    assert out["baseline_mean"] == pytest.approx(0.435)
    assert out["time_to_score"][0]["first"]["episodes"] == 10  # 0.45 >= the baseline's 0.435


def test_keep_moving_gives_the_probability_of_holding_still_to_the_move_towards_the_centre():
    from uavrl.agents.ppo_batch import ActorRules

    from uavrl.engine.simulator import N_ACTIONS
    from uavrl.world.grid import DOWN, HOVER, LEFT, UP

    torch.manual_seed(1)
    net = torch.nn.Sequential(torch.nn.Linear(EGO_FEATURES, N_ACTIONS))
    actor = ActorRules(net, 0.0, keep_moving=True)
    obs = torch.rand((3, EGO_FEATURES)) * 0.1
    obs[:, 0], obs[:, 1] = 0.3, 0.1  # east of the centre: the move towards it is LEFT
    obs[:, 2] = torch.tensor([-1.0, 0.0, 1.0])  # the lowest level, a middle one, the highest
    with torch.no_grad():
        got = actor(obs).exp()
        p = torch.softmax(net(obs), 1)
    for row, blocked in enumerate([DOWN, None, UP]):
        want = p[row].clone()
        held = [HOVER] + ([blocked] if blocked is not None else [])
        want[LEFT] += want[held].sum()
        want[held] = 0.0
        torch.testing.assert_close(got[row], want, atol=1e-6, rtol=1e-5)
    assert torch.allclose(got.sum(1), torch.ones(3))


def test_a_keep_moving_policy_never_hovers():
    sim = small_sim(steps=20)
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "hold": "move"}, 4)
    agent.learn(3)
    sim.reset(seed=1)
    while not sim.done:
        action = agent.act(agent.observe(sim), sim)
        assert (action != 6).all()  # HOVER
        sim.step(action)


def test_keep_moving_on_one_altitude_level_gives_up_and_down_away_too():
    """With one level the altitude feature is 0 (as a middle level's) and both vertical moves
    are always blocked: a single-level actor treats UP and DOWN as holding still."""
    from uavrl.agents.ppo_batch import ActorRules

    from uavrl.engine.simulator import N_ACTIONS
    from uavrl.world.grid import BACK, DOWN, HOVER, UP

    torch.manual_seed(2)
    net = torch.nn.Sequential(torch.nn.Linear(EGO_FEATURES, N_ACTIONS))
    actor = ActorRules(net, 0.0, keep_moving=True, single_level=True)
    obs = torch.rand((4, EGO_FEATURES)) * 0.1
    obs[:, 0], obs[:, 1], obs[:, 2] = 0.1, 0.4, 0.0  # north of the centre: towards it is BACK
    with torch.no_grad():
        got = actor(obs).exp()
        p = torch.softmax(net(obs), 1)
    want = p.clone()
    want[:, BACK] += p[:, [HOVER, UP, DOWN]].sum(1)
    want[:, [HOVER, UP, DOWN]] = 0.0
    torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)


def test_a_keep_moving_policy_on_one_level_never_holds_still():
    from uavrl.world.grid import DOWN, HOVER, UP

    sim = make_simulator(get_task("paper-1level-v1"), seed=0)
    assert sim.grid.n_levels == 1
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "hold": "move"}, 3)
    assert agent.actor.single_level
    obs = torch.as_tensor(agent.observe(sim))
    with torch.no_grad():
        probs = agent.actor(obs).exp()
    assert float(probs[:, [HOVER, UP, DOWN]].max()) < 1e-30
    assert (
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "hold": "move"}, 3).actor.single_level
        is False
    )


@pytest.mark.parametrize("radius", [1.5, 2.0])
def test_centre_radius_past_the_farthest_clipped_offset_is_refused(radius):
    """Offsets are clipped to [-1, 1], so no UAV is farther than sqrt(2) area radii: a larger
    radius could never act."""
    with pytest.raises(ConfigError, match="centre_radius") as exc:
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "centre_radius": radius}, 0)
    assert len(str(exc.value).splitlines()) == 1 and "1.41421" in str(exc.value)
    registry.make_direct("ppo_batch", small_sim(), {**FAST, "centre_radius": float(np.sqrt(2.0))}, 0)


def test_a_hover_bias_start_is_the_centre_rule_stopping_at_the_disc():
    """``hover_bias`` b: the default's weights with b on the hovering logit; with ``centre_radius``
    the untrained greedy policy flies towards the area's centre outside the disc and hovers inside."""
    from uavrl.world.grid import HOVER

    sim = small_sim(steps=60)
    plain = registry.make_direct("ppo_batch", sim, FAST, 0)
    biased = registry.make_direct("ppo_batch", sim, {**FAST, "hover_bias": 5.0}, 0)
    a, b = plain.actor.state_dict(), biased.actor.state_dict()
    last = [k for k in a if k.endswith("bias")][-1]
    for k in a:
        want = a[k].clone()
        if k == last:
            want[HOVER] += 5.0
        torch.testing.assert_close(b[k], want, rtol=0, atol=0)
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "hover_bias": 5.0, "centre_radius": 0.4}, 0)
    sim.reset(seed=0)
    dep = sim.deployment
    radius = np.maximum(dep.area_radius_m, sim.grid.cell_m)
    inside = outside = 0
    for _ in range(60):
        if sim.done:
            break
        off = np.clip((sim.positions_m()[:, :2] - dep.area_xy_m) / radius[:, None], -1, 1)
        action = agent.act(agent.observe(sim), sim)
        for n in range(sim.n_uavs):
            ox, oy = off[n]
            if np.hypot(ox, oy) > 0.4 + 1e-6:
                assert action[n] == ((2 if ox > 0 else 3) if abs(ox) >= abs(oy) else (1 if oy > 0 else 0))
                outside += 1
            elif np.hypot(ox, oy) < 0.4 - 1e-6:
                assert action[n] == HOVER
                inside += 1
        sim.step(action)
    assert inside > 0 and outside > 0


def test_a_centre_prior_start_flies_to_the_area_centres_and_hovers_there():
    """``centre_prior``: the untrained greedy policy is the circle centres' rule read off the
    simulator (the larger offset closed first; within CENTRE_TOL area radii down, then hover), and the
    episode ends with every UAV at its area's centre within that tolerance, at the lowest level."""
    from uavrl.agents.ppo_batch import CENTRE_TOL

    from uavrl.world.grid import DOWN, HOVER

    sim = small_sim(steps=300)
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "centre_prior": 5.0}, 0)
    sim.reset(seed=0)
    dep = sim.deployment
    radius = np.maximum(dep.area_radius_m, sim.grid.cell_m)
    hovered = 0
    while not sim.done:
        off = np.clip((sim.positions_m()[:, :2] - dep.area_xy_m) / radius[:, None], -1, 1)
        action = agent.act(agent.observe(sim), sim)
        for n in range(sim.n_uavs):
            ox, oy = off[n]
            if max(abs(ox), abs(oy)) <= CENTRE_TOL - 1e-6:
                assert action[n] == (HOVER if sim.positions[n, 2] == 0 else DOWN)
                hovered += int(sim.positions[n, 2] == 0)
            elif max(abs(ox), abs(oy)) > CENTRE_TOL + 1e-6:
                assert action[n] == ((2 if ox > 0 else 3) if abs(ox) >= abs(oy) else (1 if oy > 0 else 0))
        sim.step(action)
    assert hovered > 0
    end = np.abs(sim.positions_m()[:, :2] - dep.area_xy_m) / radius[:, None]
    assert (end.max(axis=1) <= CENTRE_TOL + 1e-6).all(), end
    assert (sim.positions[:, 2] == 0).all()


def test_a_centre_prior_policy_trains_and_its_file_keeps_the_rule(tmp_path):
    params = {**FAST, "centre_prior": 3.0, "critic": "central"}
    agent = registry.make_direct("ppo_batch", small_sim(), params, 0)
    agent.learn(3)
    assert agent.updates > 0
    agent.save(tmp_path / "agent.pt")
    other = registry.make_direct("ppo_batch", small_sim(seed=2), params, 9)
    other.load(tmp_path / "agent.pt")
    sim = small_sim(seed=2)
    sim.reset(seed=0)
    obs = other.observe(sim)
    with torch.no_grad():
        want = agent.actor(torch.as_tensor(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(other.act(obs, sim), want)
    plain = registry.make_direct("ppo_batch", small_sim(), {**params, "centre_prior": 0.0}, 0)
    with pytest.raises(ConfigError, match="agent file"):  # the rule is part of the policy
        plain.load(tmp_path / "agent.pt")


def test_the_centre_rule_on_observations_written_by_hand():
    from uavrl.agents.ppo_batch import centre_rule

    from uavrl.world.grid import BACK, DOWN, FRONT, HOVER, LEFT, RIGHT

    obs = torch.zeros((6, 4))
    obs[:, :3] = torch.tensor(
        [
            [0.5, 0.1, 0.0],  # x first: the larger offset, centre to the left
            [-0.1, -0.3, 0.0],  # y: centre in front
            [0.01, 0.4, 0.0],  # y: centre behind
            [-0.3, 0.015, 0.0],  # x: centre to the right
            [0.01, -0.019, 0.3],  # within 0.02 radii on both axes, above the floor: down
            [0.019, 0.0, -1.0],  # within, on the floor: hover
        ]
    )
    assert centre_rule(obs).tolist() == [LEFT, FRONT, BACK, RIGHT, DOWN, HOVER]
    assert centre_rule(obs, single_level=True).tolist() == [LEFT, FRONT, BACK, RIGHT, HOVER, HOVER]


def test_prior_kl_is_the_divergence_from_the_rules_policy_computed_by_hand():
    """``prior_kl``'s term: KL(pi || pi_0) for an actor whose network outputs a known logit vector
    z (zero weights, bias z), pi = softmax(z + c e_rule), pi_0 = softmax(c e_rule), summed by hand."""
    import math

    from uavrl.agents.ppo_batch import prior_kl

    from uavrl.world.grid import HOVER, LEFT

    c = 2.0
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "centre_prior": c, "prior_kl": 1.0}, 0)
    z = [0.3, -0.2, 0.5, 0.0, 1.1, -0.7, 0.2]
    with torch.no_grad():
        agent.actor[-1].weight.zero_()
        agent.actor[-1].bias.copy_(torch.tensor(z))
    obs = torch.zeros((2, agent.n_features))
    obs[0, :3] = torch.tensor([0.5, 0.1, 0.0])  # the rule: LEFT (x first, centre to the left)
    obs[1, :3] = torch.tensor([0.01, 0.0, -1.0])  # within the tolerance, on the floor: HOVER
    with torch.no_grad():
        got = prior_kl(agent.actor(obs), agent.actor.rules_alone(obs))
    for row, rule in enumerate((LEFT, HOVER)):
        logits = [z[a] + (c if a == rule else 0.0) for a in range(7)]
        norm = sum(math.exp(v) for v in logits)
        pi = [math.exp(v) / norm for v in logits]
        pi0 = [(math.exp(c) if a == rule else 1.0) / (math.exp(c) + 6) for a in range(7)]
        want = sum(p * math.log(p / q) for p, q in zip(pi, pi0, strict=True))
        assert float(got[row]) == pytest.approx(want, rel=1e-5)
    alone = agent.actor.rules_alone(obs)[0]
    assert float(alone[LEFT]) == pytest.approx(c - math.log(math.exp(c) + 6), rel=1e-6)
    with torch.no_grad():
        agent.actor[-1].bias.zero_()
        assert float(prior_kl(agent.actor(obs), agent.actor.rules_alone(obs)).abs().max()) < 1e-6


def test_prior_kl_keeps_the_trained_actor_nearer_the_rule_and_needs_a_prior():
    params = {**FAST, "centre_prior": 2.0, "learning_rate": 0.01}
    kls = []
    for beta in (0.0, 20.0):
        agent = registry.make_direct("ppo_batch", small_sim(), {**params, "prior_kl": beta}, 0)
        agent.learn(6)
        obs = agent.buf["obs"].reshape(-1, agent.n_features)
        with torch.no_grad():
            kls.append(
                float(
                    agent.actor(obs).exp().mul(agent.actor(obs) - agent.actor.rules_alone(obs)).sum(-1).mean()
                )
            )
    assert kls[1] < kls[0], kls
    with pytest.raises(ConfigError, match="agents.ppo_batch.prior_kl") as err:
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "prior_kl": 1.0}, 0)
    assert "\n" not in str(err.value)


def test_centre_settle_weakens_the_prior_only_within_the_centre_tolerance(tmp_path):
    """``centre_settle`` s: with the network's logits at 0 the rule's action has log-probability
    s c - log(e^(s c) + 6) at the centre and c - log(e^c + 6) on the way there (closed forms); the
    greedy untrained policy is still the rule; the file keeps s; s without a prior is refused."""
    import math

    from uavrl.world.grid import DOWN, HOVER, LEFT

    c, s = 3.0, 0.25
    params = {**FAST, "centre_prior": c, "centre_settle": s}
    agent = registry.make_direct("ppo_batch", small_sim(), params, 0)
    obs = torch.zeros((3, agent.n_features))
    obs[0, :3] = torch.tensor([0.5, 0.1, 0.0])  # on the way: LEFT, the full prior
    obs[1, :3] = torch.tensor([0.01, -0.015, 0.3])  # at the centre, above the floor: DOWN, s x c
    obs[2, :3] = torch.tensor([0.019, 0.0, -1.0])  # at the centre, on the floor: HOVER, s x c
    with torch.no_grad():
        alone = agent.actor.rules_alone(obs)
        greedy = agent.actor(obs).argmax(-1)
    assert float(alone[0, LEFT]) == pytest.approx(c - math.log(math.exp(c) + 6), rel=1e-6)
    for row, rule in ((1, DOWN), (2, HOVER)):
        assert float(alone[row, rule]) == pytest.approx(s * c - math.log(math.exp(s * c) + 6), rel=1e-6)
        assert float(alone[row, LEFT if rule != LEFT else HOVER]) == pytest.approx(
            -math.log(math.exp(s * c) + 6), rel=1e-6
        )
    assert greedy.tolist() == [LEFT, DOWN, HOVER]
    wide = registry.make_direct("ppo_batch", small_sim(), {**params, "settle_radius": 0.6}, 0)
    with torch.no_grad():
        wide_alone = wide.actor.rules_alone(obs)  # row 0 (0.5 radii out) is now in the square too
    assert float(wide_alone[0, LEFT]) == pytest.approx(s * c - math.log(math.exp(s * c) + 6), rel=1e-6)
    with pytest.raises(ConfigError, match="agents.ppo_batch.settle_radius"):
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "centre_prior": c, "settle_radius": 0.6}, 0)
    agent.save(tmp_path / "agent.pt")
    other = registry.make_direct("ppo_batch", small_sim(), {**params, "centre_settle": 1.0}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        other.load(tmp_path / "agent.pt")
    with pytest.raises(ConfigError, match="agents.ppo_batch.centre_settle") as err:
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "centre_settle": 0.5}, 0)
    assert "\n" not in str(err.value)
