"""The batched simulator equals B independent simulators step for step; its vector and SB3 faces."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine import batch_world
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import global_state, observe, rich_features
from uavrl.engine.simulator import Simulator

B = 3


@pytest.fixture(scope="module")
def quick_config():
    """120 UEs, a 9-step battery (episodes end often), random starts (the generators matter)."""
    return preset("paper").with_overrides(
        {"users.n_users": 120, "uav.battery_steps": 9, "uav.start_mode": "random"}
    )


def assert_lockstep(batch: BatchedSimulator, sims: list[Simulator], steps: int, seed: int) -> int:
    """Step ``batch`` and ``sims`` with the same actions; every output equal. Returns episodes ended."""
    rng = np.random.default_rng(seed)
    obs = batch.reset(seed=seed)
    for b, sim in enumerate(sims):
        sim.reset(seed=seed + b)
        n = sim.n_uavs
        np.testing.assert_array_equal(obs[b, :n], observe(sim, "position"))
        assert not obs[b, n:].any()  # padding
    ended = 0
    for _ in range(steps):
        actions = rng.integers(0, 7, (batch.n_envs, batch.n_uavs))
        res = batch.step(actions)
        obs = batch.observations()
        states, finals = batch.global_states(), batch.final_global_states(res)
        for b, sim in enumerate(sims):
            n = sim.n_uavs
            one = sim.step(actions[b, :n])
            full = n == batch.n_uavs  # the global state's layout is the padded one
            np.testing.assert_array_equal(res.rewards[b, :n], one.rewards)
            assert res.system_rewards[b] == one.system_reward
            assert res.terminated[b] == one.terminated and res.truncated[b] == one.truncated
            assert res.coverage[b] == sim.stats.coverage
            if one.terminated or one.truncated:
                ended += 1
                stats = sim.stats
                np.testing.assert_array_equal(res.final_positions[b, :n], sim.positions)
                np.testing.assert_array_equal(res.final_served[b, :n], sim.served)
                np.testing.assert_array_equal(res.final_uav_returns[b, :n], stats.uav_returns)
                assert res.episode_steps[b] == stats.steps
                assert res.episode_returns[b] == pytest.approx(stats.system_return, rel=0, abs=0)
                if full:
                    np.testing.assert_array_equal(finals[b], global_state(sim))
                sim.reset()  # the independent simulator restarts by hand; the batch did it itself
            np.testing.assert_array_equal(obs[b, :n], observe(sim, "position"))
            if full:
                np.testing.assert_array_equal(states[b], global_state(sim))
            np.testing.assert_array_equal(batch.simulators[b].positions, sim.positions)
            np.testing.assert_array_equal(batch.simulators[b].served, sim.served)
    return ended


def test_copies_equal_independent_simulators_step_for_step(quick_config):
    batch = BatchedSimulator.copies(B, quick_config)
    assert batch.shares_model
    sims = [Simulator(quick_config, 0, record_trajectory=False) for _ in range(B)]
    ended = assert_lockstep(batch, sims, steps=30, seed=7)
    assert ended >= B * 3  # the auto-reset was exercised in every deployment


def test_copies_share_the_model_memory_but_not_its_array_objects(quick_config):
    """Each deployment's model record views the shared arrays (one power table in memory) through
    array objects of its own, so that threads never update one reference count together."""
    batch = BatchedSimulator.copies(3, quick_config)
    shared = batch.simulators[0].backend.model
    records = list(batch._models)
    assert len(records) == 3 and batch.shares_model
    for field in ("power_table", "targets_xy", "area_mask"):
        arrays = [getattr(r, field) for r in records]
        for a in arrays:
            assert np.shares_memory(a, getattr(shared, field))
            np.testing.assert_array_equal(a, getattr(shared, field))
        assert len({id(a) for a in arrays}) == 3
    assert not BatchedSimulator.layouts([0, 1], quick_config).shares_model


def test_different_layouts_padded_equal_independent_simulators(quick_config):
    seeds = [0, 1, 2]
    batch = BatchedSimulator.layouts(seeds, quick_config)
    sims = [Simulator(quick_config, s, record_trajectory=False) for s in seeds]
    counts = [s.n_uavs for s in sims]
    assert batch.n_uavs == max(counts)
    np.testing.assert_array_equal(batch.mask.sum(axis=1), counts)
    assert_lockstep(batch, sims, steps=20, seed=3)


def test_fixed_start_copies_restart_where_the_paper_starts():
    cfg = preset("paper").with_overrides({"users.n_users": 120, "uav.battery_steps": 4})
    batch = BatchedSimulator.copies(2, cfg)
    batch.reset(seed=0)
    start = batch.simulators[0].fixed_start
    for _ in range(4):
        res = batch.step(np.random.default_rng(0).integers(0, 7, (2, batch.n_uavs)))
    assert res.done.all()
    for sim in batch.simulators:
        np.testing.assert_array_equal(sim.positions, start)


def test_bad_actions_are_refused_naming_the_field(quick_config):
    batch = BatchedSimulator.copies(2, quick_config)
    batch.reset(seed=0)
    with pytest.raises(ConfigError, match="actions"):
        batch.step(np.full((2, batch.n_uavs), 7))
    with pytest.raises(ConfigError, match="actions"):
        batch.step(np.zeros((3, batch.n_uavs), dtype=np.int64))


def test_rich_features_are_the_observation_modules(quick_config):
    sim = Simulator(quick_config, 0, record_trajectory=False)
    sim.reset(seed=0)
    sim.step(np.random.default_rng(0).integers(0, 7, sim.n_uavs))
    got = rich_features(sim, sim.positions, sim.served, sim.associated, sim.battery / sim.battery_capacity)
    np.testing.assert_array_equal(got, observe(sim, "rich"))


def test_vector_env_matches_the_joint_env(quick_config):
    from gymnasium.vector import AutoresetMode

    from uavrl.envs.gym_env import UAVBSEnv
    from uavrl.envs.vector_env import UAVBSVectorEnv

    envs = UAVBSVectorEnv(num_envs=2, config=quick_config, observation="rich")
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    singles = [UAVBSEnv(config=quick_config, observation="rich") for _ in range(2)]
    obs, _ = envs.reset(seed=5)
    assert obs.shape == envs.observation_space.shape
    for b, env in enumerate(singles):
        o, _ = env.reset(seed=5 + b)
        np.testing.assert_allclose(obs[b], o)
    rng = np.random.default_rng(0)
    finals = 0
    for _ in range(12):
        actions = rng.integers(0, 7, envs.action_space.shape)
        obs, reward, term, trunc, info = envs.step(actions)
        assert envs.observation_space.contains(obs)
        for b, env in enumerate(singles):
            o, r, te, tr, _ = env.step(actions[b])
            assert reward[b] == r and term[b] == te and trunc[b] == tr
            if te or tr:
                finals += 1
                assert info["_final_obs"][b]
                np.testing.assert_allclose(info["final_obs"][b], o)
                assert info["episode"]["l"][b] == env.sim.stats.steps
                o, _ = env.reset()
            np.testing.assert_allclose(obs[b], o)
    assert finals >= 2


def test_sb3_face_over_b_times_n_uavs_trains(quick_config):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from uavrl.envs.sb3_vecenv import UAVVecEnv

    batch = BatchedSimulator.layouts([0, 1], quick_config)
    venv = UAVVecEnv(batch)
    assert venv.num_envs == int(batch.mask.sum())
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (venv.num_envs, 3)
    dones_seen = 0
    for _ in range(9):
        obs, rewards, dones, infos = venv.step(np.zeros(venv.num_envs, dtype=np.int64))
        dones_seen += int(dones.sum())
    assert dones_seen == venv.num_envs  # the 9-step battery ends every deployment's episode once
    assert sum("uavrl_episode" in i for i in infos) == 2
    assert all("terminal_observation" in i for i in infos)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=52, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 8 * venv.num_envs)
    assert model.num_timesteps >= 2 * 8 * venv.num_envs


def test_local_observations_read_rows_brought_up_to_date(quick_config):
    """The batched step keeps no power rows; what reads them (``local``) sees them synced."""
    batch = BatchedSimulator.copies(2, quick_config)
    sims = [Simulator(quick_config, 0, record_trajectory=False) for _ in range(2)]
    batch.reset(seed=11)
    for b, sim in enumerate(sims):
        sim.reset(seed=11 + b)
    rng = np.random.default_rng(1)
    for _ in range(5):
        actions = rng.integers(0, 7, (2, batch.n_uavs))
        res = batch.step(actions)
        for b, sim in enumerate(sims):
            sim.step(actions[b])
            if res.done[b]:
                sim.reset()
        got = batch.observations("local")
        for b, sim in enumerate(sims):
            np.testing.assert_array_equal(got[b], observe(sim, "local"))


def test_a_snapshot_mid_episode_continues_exactly_in_a_new_batch(quick_config):
    cfg = quick_config.with_overrides({"uav.start_mode": "random"})
    rng = np.random.default_rng(11)
    actions = rng.integers(0, 7, (40, 3, BatchedSimulator.copies(1, cfg).n_uavs))
    batch = BatchedSimulator.copies(3, cfg)
    batch.reset(seed=5)
    for a in actions[:13]:  # mid-episode, after auto-resets that drew new random starts
        batch.step(a)
    arrays, rngs = batch.snapshot()
    after = [batch.step(a) for a in actions[13:]]
    other = BatchedSimulator.copies(3, cfg)
    other.restore_snapshot(arrays, rngs)
    for a, want in zip(actions[13:], after):
        got = other.step(a)
        np.testing.assert_array_equal(got.rewards, want.rewards)
        np.testing.assert_array_equal(got.final_positions[got.done], want.final_positions[want.done])
        np.testing.assert_array_equal(got.episode_returns, want.episode_returns)
    np.testing.assert_array_equal(other.observations("rich"), batch.observations("rich"))
    with pytest.raises(ConfigError, match="snapshot"):
        BatchedSimulator.copies(2, cfg).restore_snapshot(arrays, rngs)


# ----------------------------------------------------------------------------- every world
_QUICK = {"users.n_users": 120, "uav.battery_steps": 12, "uav.start_mode": "random"}
_STEP = {"world.step_duration_s": 4.0, "channel.rate_threshold_bps": 4750.0}
WORLDS = {
    "mobile": {**_STEP, "mobility.user_model": "random_waypoint"},
    "aftershock": {
        **_STEP,
        "aftershock.aftershock_mode": "schedule",
        "aftershock.schedule_s": [8.0, 20.0],
        "aftershock.schedule_tbs": [1, 2],
    },
    "energy": {**_STEP, "energy.battery_model": "rotary_wing", "energy.battery_j": 7_000.0},
    "disaster": {
        **_STEP,
        "mobility.user_model": "group",
        "aftershock.aftershock_mode": "poisson",
        "aftershock.rate_per_s": 1.0 / 16.0,
        "energy.battery_model": "rotary_wing",
        "energy.battery_j": 7_000.0,
    },
    # groups whose members reach their wander limit and their speed cap within a few steps
    "groups": {**_STEP, "mobility.user_model": "group", "mobility.group_radius_m": 1.5},
}
"""The dynamic tasks' worlds (uavrl.tasks.dynamic) on 12-step episodes, events due within them."""


def world_config(name: str):
    return preset("paper").with_overrides({**_QUICK, **WORLDS[name]})


@pytest.mark.parametrize("world", sorted(WORLDS))
def test_copies_in_every_world_equal_independent_simulators_step_for_step(world):
    cfg = world_config(world)
    batch = BatchedSimulator.copies(B, cfg)
    assert not batch.simulators[0].world.static
    assert len({id(s.world) for s in batch.simulators}) == B  # a world of each copy's own
    sims = [Simulator(cfg, 0, record_trajectory=False) for _ in range(B)]
    assert assert_lockstep(batch, sims, steps=30, seed=7) >= B  # every copy restarted
    for mode in ("rich", "ego"):
        np.testing.assert_array_equal(batch.observations(mode), np.stack([observe(s, mode) for s in sims]))


def test_shadowed_layouts_padded_equal_independent_simulators():
    """Each copy its own layout and so its own A2G shadowing: the batch equals lone simulators."""
    cfg = preset("urban").with_overrides({**_QUICK, **_SHADOWED})
    seeds = [0, 1, 2]
    batch = BatchedSimulator.layouts(seeds, cfg)
    sims = [Simulator(cfg, s, record_trajectory=False) for s in seeds]
    assert all(s.backend.model.shadow.on for s in batch.simulators)
    assert assert_lockstep(batch, sims, steps=30, seed=5) >= B


def test_copies_with_a_new_layout_every_episode_equal_independent_simulators():
    from uavrl.tasks.layouts import LayoutPerEpisode

    cfg = preset("paper").with_overrides(_QUICK)
    pool = [0, 3]  # both give the paper's 8 UAVs
    batch = BatchedSimulator.for_training(LayoutPerEpisode(cfg, pool), B, layout_per_episode=True)
    sims = [LayoutPerEpisode(cfg, pool) for _ in range(B)]
    assert assert_lockstep(batch, sims, steps=40, seed=2) >= B
    np.testing.assert_array_equal(batch.observations("ego"), np.stack([observe(s, "ego") for s in sims]))
    layouts = {s.layout for s in batch.simulators}
    assert layouts == {s.layout for s in sims} and len(layouts) >= 1


def test_a_pool_no_larger_than_the_batch_keeps_one_layout_per_copy():
    """Copy b keeps the pool's layout b mod P and restarts in the compiled call: it steps as a lone
    simulator of that layout's deployment; the batch records the layouts its copies played."""
    from uavrl.engine.batched import training_batches
    from uavrl.tasks.layouts import LayoutPerEpisode

    cfg = preset("paper").with_overrides(_QUICK)
    pool = [0, 3]
    world = LayoutPerEpisode(cfg, pool)
    batch = BatchedSimulator.for_training(world, B)
    assert batch.layout_mode == "fixed" and batch._kernel_reset.all() and len(pool) < B
    sims = [Simulator(deployment=world.deployment_of(pool[b % 2]), record_trajectory=False) for b in range(B)]
    assert assert_lockstep(batch, sims, steps=40, seed=4) >= B
    assert training_batches(world) == [{"copies": B, "layouts": "fixed", "played": [0, 3]}]
    fewer = LayoutPerEpisode(cfg, [0, 3, 5, 6])  # more layouts than copies: drawn per episode
    assert BatchedSimulator.for_training(fewer, B).layout_mode == "per_episode"


_SHADOWED = {"channel.a2g_shadowing": "uma_av", "channel.outside_validity": "extrapolate"}
"""The UAV-UE link's layout shadowing (TR 36.777 Table B-3 sigmas, extrapolated to 500 m)."""


_BACKHAUL = {
    "channel.backhaul_model": "uma_av",
    "channel.backhaul_interference": "tbs",
    "channel.backhaul_threshold_db": 3.0,
    "uav.altitude_max_m": 300.0,
}
"""TR 36.777's backhaul condition, binding: a UAV whose backhaul SINR is below 3 dB serves nobody."""


@pytest.mark.parametrize("world", ["static", "shadowed", "backhaul", "mobile", "aftershock", "energy"])
def test_the_fast_batch_equals_reference_simulators(world):
    """The compiled batch against the readable reference, one simulator per copy: same nodes and
    served counts at every step, rewards to rounding, the same episode ends."""
    if world == "backhaul":
        cfg = preset("urban-3gpp").with_overrides({**_QUICK, **_BACKHAUL})
    elif world in ("static", "shadowed"):
        cfg = preset("urban" if world == "shadowed" else "paper").with_overrides(_QUICK)
        cfg = cfg.with_overrides(_SHADOWED if world == "shadowed" else {})
    else:
        cfg = world_config(world)
    batch = BatchedSimulator.copies(2, cfg)
    refs = [Simulator(cfg, 0, backend="reference", record_trajectory=False) for _ in range(2)]
    batch.reset(seed=4)
    for b, ref in enumerate(refs):
        ref.reset(seed=4 + b)
    rng = np.random.default_rng(0)
    for _ in range(25):
        actions = rng.integers(0, 7, (2, batch.n_uavs))
        res = batch.step(actions)
        for b, ref in enumerate(refs):
            one = ref.step(actions[b])
            np.testing.assert_allclose(res.rewards[b], one.rewards, rtol=0, atol=1e-12)
            assert (res.terminated[b], res.truncated[b]) == (one.terminated, one.truncated)
            if one.terminated or one.truncated:
                np.testing.assert_array_equal(res.final_served[b], one.served)
                ref.reset()
            np.testing.assert_array_equal(batch.simulators[b].positions, ref.positions)
            np.testing.assert_array_equal(batch.simulators[b].served, ref.served)


def test_a_reference_batch_steps_its_copies_one_by_one_as_lone_simulators():
    cfg = world_config("mobile")
    batch = BatchedSimulator.copies(2, cfg, backend="reference")
    sims = [Simulator(cfg, 0, backend="reference", record_trajectory=False) for _ in range(2)]
    assert assert_lockstep(batch, sims, steps=15, seed=1) >= 2


def test_a_lone_simulator_is_a_batch_of_one_stepped_in_place():
    cfg = world_config("energy")
    sim = Simulator(cfg, 0, record_trajectory=False)
    batch = BatchedSimulator.of(sim)
    assert batch.simulators[0] is sim and batch.n_envs == 1
    twin = Simulator(cfg, 0, record_trajectory=False)
    assert_lockstep(batch, [twin], steps=20, seed=5)
    np.testing.assert_array_equal(sim.positions, twin.positions)


def test_final_local_observations_and_stats_are_read_before_the_restart():
    cfg = world_config("mobile")
    batch = BatchedSimulator.copies(2, cfg, final_modes=("position", "local"), rate_loss=True)
    sims = [Simulator(cfg, 0, record_trajectory=False) for _ in range(2)]
    batch.reset(seed=3)
    for b, sim in enumerate(sims):
        sim.reset(seed=3 + b)
    rng = np.random.default_rng(3)
    ended = 0
    for _ in range(13):
        actions = rng.integers(0, 7, (2, batch.n_uavs))
        res = batch.step(actions)
        final = batch.final_observations(res, "local")
        for b, sim in enumerate(sims):
            sim.step(actions[b])
            if sim.done:
                ended += 1
                np.testing.assert_array_equal(final[b], observe(sim, "local"))
                got, want = batch.final_stats(res, b), sim.stats
                np.testing.assert_array_equal(got.uav_returns, want.uav_returns)
                assert (got.steps, got.system_return) == (want.steps, want.system_return)
                assert got.coverage == want.coverage
                assert batch.final_rate_loss(b) == sim.tbs_rate_loss()
                sim.reset()
        want = np.stack([observe(s, "local") for s in sims])
        np.testing.assert_array_equal(batch.observations("local"), want)
    assert ended == 2
    with pytest.raises(ConfigError, match="observation"):
        batch.final_observations(res, "rich")


def snapshot_batch(name: str) -> BatchedSimulator:
    """A small batch of world ``name`` (a WORLDS key, ``static``, ``layouts``, ``reference`` or a
    registered task id)."""
    from uavrl.tasks.layouts import LayoutPerEpisode
    from uavrl.tasks.registry import make_simulator

    if name == "static":
        return BatchedSimulator.copies(B, preset("paper").with_overrides(_QUICK))
    if name == "layouts":
        pool = LayoutPerEpisode(preset("paper").with_overrides(_QUICK), [0, 3])
        return BatchedSimulator.for_training(pool, B, layout_per_episode=True)
    if name == "reference":
        return BatchedSimulator.copies(2, world_config("disaster"), backend="reference")
    if "-v" in name:
        return BatchedSimulator.for_training(make_simulator(name), 2, layout_per_episode=True)
    return BatchedSimulator.copies(B, world_config(name))


@pytest.mark.parametrize("name", ["static", "layouts", "reference", "disaster-v2", *sorted(WORLDS)])
def test_a_snapshot_of_every_world_continues_bit_for_bit(name):
    """Snapshot mid-episode (after auto-resets), keep it as a checkpoint would (tensors of
    numbers, JSON), restore it into a new batch: the same steps as the uninterrupted batch."""
    import json

    before, after = (150, 140) if "-v" in name else (17, 20)  # the task's aftershocks fall in it
    batch = snapshot_batch(name)
    rng = np.random.default_rng(11)
    actions = rng.integers(0, 7, (before + after, batch.n_envs, batch.n_uavs))
    batch.reset(seed=5)
    ended = sum(int(batch.step(a).done.sum()) for a in actions[:before])
    if "-v" not in name:  # a task's snapshot may fall in its first episodes (its aftershocks do)
        assert ended >= batch.n_envs  # the snapshot is of later episodes
    arrays, states = batch.snapshot()
    arrays = {k: np.array(v) for k, v in arrays.items()}
    states = json.loads(json.dumps(states))
    other = snapshot_batch(name)
    other.restore_snapshot(arrays, states)
    for mode in ("position", "rich", "ego"):
        np.testing.assert_array_equal(other.observations(mode), batch.observations(mode))
    for a in actions[before:]:
        want, got = batch.step(a), other.step(a)
        for field in ("rewards", "system_rewards", "terminated", "truncated", "episode_returns", "battery"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
        np.testing.assert_array_equal(got.final_positions[got.done], want.final_positions[want.done])
        np.testing.assert_array_equal(other.global_states(), batch.global_states())
    for mode in ("rich", "ego"):
        np.testing.assert_array_equal(other.observations(mode), batch.observations(mode))


def test_a_snapshot_goes_back_only_into_a_batch_of_the_same_copies():
    arrays, states = (b := snapshot_batch("mobile")).reset(seed=0) is not None and b.snapshot()
    with pytest.raises(ConfigError, match="snapshot"):
        snapshot_batch("static").restore_snapshot(arrays, states)
    arrays["actions_0"] = np.zeros((3, 2), dtype=np.int64)
    with pytest.raises(ConfigError, match="actions_0"):
        snapshot_batch("mobile").restore_snapshot(arrays, states)


@pytest.mark.parametrize("task", ["disaster-v1", "disaster-v2", "disaster-v3", "disaster-v4", "energy-v2"])
def test_copies_of_the_registered_dynamic_tasks_equal_independent_simulators(task, monkeypatch):
    """The tasks themselves (disaster: 200 targets walking in groups, Poisson aftershocks, the joule
    battery; v2: the kinetic energy of every change of velocity too; v3: every survivor shared out
    among the UAVs again at each aftershock): whole episodes, their aftershocks and the resets."""
    from uavrl.tasks.registry import make_simulator
    from uavrl.world import dynamics

    failures = []
    real = dynamics.apply_failure
    monkeypatch.setattr(dynamics, "apply_failure", lambda *a: failures.append(a[1]) or real(*a))
    batch = BatchedSimulator.for_training(make_simulator(task), 2, layout_per_episode=True)
    accel = 0 if task.endswith("v1") else batch_world.ACCEL
    world = batch_world.GROUP | batch_world.EVENTS | batch_world.WALK if task.startswith("disaster") else 0
    assert all(m == batch_world.ENERGY | accel | world for m in batch._world_mode)  # compiled, all of it
    sims = [make_simulator(task) for _ in range(2)]
    assert assert_lockstep(batch, sims, steps=310, seed=7) >= 2  # both disaster copies plan aftershocks
    assert len(failures) >= (4 if world else 0)  # aftershocks fired in the batch and the lone simulators
