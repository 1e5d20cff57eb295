"""The spatial backend: the reference's exact served counts, and the cutoff against a brute force."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.config import preset
from uavrl.errors import ConfigError
from uavrl.network import evaluate_network, tbs_power_w
from uavrl.simulator import Simulator

CASES = [
    ({}, 0),  # the paper: UEs on grid nodes, the power table
    ({"users.n_users": 300, "uav.start_mode": "random"}, 1),
    ({"users.on_grid": False, "users.n_users": 200}, 2),  # off the grid: the formula
    ({"channel.out_of_range_uavs": "silent"}, 3),  # UAVs silent beyond d_thruav
]


@pytest.mark.parametrize(("overrides", "seed"), CASES)
def test_spatial_backend_serves_exactly_as_the_reference_step_for_step(overrides, seed):
    cfg = preset("paper").with_overrides({**overrides, "uav.battery_steps": 40})
    ref = Simulator(cfg, seed, backend="reference", record_trajectory=False)
    spa = Simulator(deployment=ref.deployment, backend="spatial", record_trajectory=False)
    ref.reset(seed=3)
    spa.reset(seed=3)
    np.testing.assert_array_equal(spa.served, ref.served)
    rng = np.random.default_rng(seed)
    for _ in range(80):
        actions = rng.integers(0, 7, ref.n_uavs)
        a, b = ref.step(actions), spa.step(actions)
        np.testing.assert_array_equal(b.served, a.served)
        np.testing.assert_array_equal(b.associated, a.associated)
        np.testing.assert_allclose(b.rewards, a.rewards, rtol=0, atol=1e-12)
        assert (b.terminated, b.truncated) == (a.terminated, a.truncated)
        np.testing.assert_array_equal(spa.positions, ref.positions)
        if ref.done:
            ref.reset()
            spa.reset()
    np.testing.assert_array_equal(spa.evaluate_at(ref.fixed_start), ref.evaluate_at(ref.fixed_start))


def brute_force_cutoff_served(sim: Simulator, cutoff_m: float) -> np.ndarray:
    """M_n with interference only from UAVs within ``cutoff_m`` (horizontal) of each UE, in numpy."""
    dep, cfg = sim.deployment, sim.config
    xyz = sim.positions_m()
    state = evaluate_network(dep, xyz, tbs_power_w(dep))
    users = dep.target_users
    n = sim.n_uavs
    uav_power = state.power_w[:n][:, users]  # (N, T)
    tbs = state.power_w[n:][:, users].sum(axis=0)
    horizontal = np.hypot(
        dep.targets_xy_m[None, :, 0] - xyz[:, None, 0], dep.targets_xy_m[None, :, 1] - xyz[:, None, 1]
    )
    within = horizontal <= cutoff_m
    serving = state.serving[users]
    served = np.zeros(n, dtype=np.int64)
    ch = cfg.channel
    noise = 10 ** ((ch.noise_psd_dbm_per_hz + 10 * np.log10(ch.bandwidth_hz)) / 10) / 1000
    for t, o in enumerate(serving):
        if not 0 <= o < n:
            continue
        others = within[:, t].copy()
        others[o] = False
        sinr = uav_power[o, t] / (tbs[t] + uav_power[others, t].sum() + noise)
        rate = ch.bandwidth_hz / state.load[o] * np.log2(1 + sinr)
        served[o] += rate >= ch.rate_threshold_bps
    return served


@pytest.mark.parametrize("cutoff_m", [600.0, 1500.0])
def test_cutoff_serves_as_a_brute_force_of_its_definition(cutoff_m):
    cfg = preset("paper").with_overrides(
        {"channel.interference_range_m": cutoff_m, "uav.start_mode": "random", "uav.coverage_m": 600.0}
    )
    sim = Simulator(cfg, 0, backend="spatial", record_trajectory=False)
    rng = np.random.default_rng(0)
    for k in range(6):
        sim.reset(seed=k)
        for _ in range(10):
            sim.step(rng.integers(0, 7, sim.n_uavs))
        np.testing.assert_array_equal(sim.served, brute_force_cutoff_served(sim, cutoff_m))


def test_a_cutoff_beyond_the_world_is_the_exact_model():
    cfg = preset("paper")
    exact = Simulator(cfg, 0, backend="spatial", record_trajectory=False)
    wide = Simulator(
        cfg.with_overrides({"channel.interference_range_m": 1e6}),
        0,
        backend="spatial",
        record_trajectory=False,
    )
    exact.reset(seed=1)
    wide.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(50):
        actions = rng.integers(0, 7, exact.n_uavs)
        np.testing.assert_array_equal(wide.step(actions).served, exact.step(actions).served)


def test_the_cutoff_is_refused_where_it_would_be_ignored_or_cut_the_serving_link():
    with pytest.raises(ConfigError, match="interference_range_m"):
        Simulator(preset("paper").with_overrides({"channel.interference_range_m": 2000.0}), 0)
    with pytest.raises(ConfigError, match="interference_range_m"):
        Simulator(
            preset("paper").with_overrides({"channel.interference_range_m": 10.0}), 0, backend="spatial"
        )
