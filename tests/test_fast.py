"""The fast path equals the readable reference: positions, served counts, rewards, SINR.

The stated tolerance: served counts and positions identical; rewards to 1e-12 absolute; SINR to a
relative 1e-9 (the two differ only in the order of floating-point operations).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavrl.core.config import preset
from uavrl.engine import fast as fastnet
from uavrl.engine.fast_model import refresh_rows
from uavrl.engine.simulator import Simulator
from uavrl.radio.models import A2G_MODELS

SINR_RTOL = 1e-9
_ABOVE_300_M = {"channel.outside_validity": "extrapolate"}
"""The paper's altitudes reach 500 m, above TR 36.777 Table B-3's 300 m."""


def _pair(cfg, scenario_seed):
    fast = Simulator(cfg, scenario_seed, backend="fast", record_trajectory=False)
    ref = Simulator(
        scenario=fast.scenario, deployment=fast.deployment, backend="reference", record_trajectory=False
    )
    return fast, ref


def _compare_sinr(fast: Simulator, ref: Simulator) -> None:
    owner, sinr = fastnet.target_sinr_now(fast.backend.state)
    state = ref.network_state()
    targets = ref.deployment.target_users
    assert np.array_equal(np.where(owner >= 0, owner, -1), state.serving[targets])
    np.testing.assert_allclose(sinr, state.sinr[targets], rtol=SINR_RTOL, atol=0)


def _run_both(fast: Simulator, ref: Simulator, seed: int, steps: int) -> None:
    a, b = fast.reset(seed=seed), ref.reset(seed=seed)
    assert np.array_equal(fast.positions, ref.positions)
    assert np.array_equal(a.served, b.served)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        act = rng.integers(0, 7, fast.n_uavs)
        a, b = fast.step(act), ref.step(act)
        assert np.array_equal(fast.positions, ref.positions)
        assert np.array_equal(a.moved, b.moved)
        assert np.array_equal(a.served, b.served)
        assert np.array_equal(a.associated, b.associated)
        np.testing.assert_allclose(a.rewards, b.rewards, atol=1e-12, rtol=0)
        assert a.terminated == b.terminated and a.truncated == b.truncated
        if fast.done:
            break
    _compare_sinr(fast, ref)
    assert fast.stats.steps == ref.stats.steps
    assert fast.stats.coverage == ref.stats.coverage
    assert fast.stats.best_coverage == ref.stats.best_coverage
    assert fast.stats.system_return == pytest.approx(ref.stats.system_return, abs=1e-9)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    preset_name=st.sampled_from(["paper", "suburban", "urban", "dense-urban", "highrise-urban"]),
    n_users=st.integers(20, 300),
    states=st.sampled_from([(0, 1, 1, 0), (0, 0, 1, 1), (0, 0, 0, 0), (1, 1, 1, 0)]),
    rate=st.sampled_from([100.0, 1000.0, 5000.0]),
    method=st.sampled_from(["birch", "region"]),
    on_grid=st.booleans(),
    g2g=st.sampled_from(["two_ray", "two_ray_crossover"]),
    angle=st.sampled_from(["degrees", "radians"]),
    far=st.sampled_from(["interfere", "silent"]),
    a2g=st.sampled_from(sorted(A2G_MODELS)),  # every registered channel model
    shadow=st.sampled_from(["off", "uma_av", "umi_av"]),  # channel.a2g_shadowing (al_hourani only)
    seed=st.integers(0, 10_000),
)
def test_fast_equals_reference_on_random_scenarios(
    preset_name, n_users, states, rate, method, on_grid, g2g, angle, far, a2g, shadow, seed
):
    if a2g != "al_hourani":
        shadow = "off"
    shadowed = {} if shadow == "off" else {"channel.a2g_shadowing": shadow, **_ABOVE_300_M}
    cfg = (
        preset(preset_name)
        .with_overrides(shadowed)
        .with_overrides(
            {
                "users.n_users": n_users,
                "tbs.states": list(states),
                "channel.rate_threshold_bps": rate,
                "channel.g2g_model": g2g,
                "channel.los_angle_unit": angle,
                "channel.out_of_range_uavs": far,
                "channel.a2g_model": a2g,
                "clustering.method": method,
                "users.on_grid": on_grid,
                "uav.battery_steps": 60,
            }
        )
    )
    fast, ref = _pair(cfg, seed)
    # the table is used exactly when on grid, and never with shadowing (a link is not its offset)
    assert fast.backend.uses_power_table == (on_grid and shadow == "off")
    _run_both(fast, ref, seed, 60)


def test_fast_equals_reference_over_a_whole_paper_episode():
    fast, ref = _pair(preset("paper"), 0)
    _run_both(fast, ref, 7, 300)


def test_power_table_equals_direct_computation():
    cfg = preset("urban")
    on = Simulator(cfg, 3, record_trajectory=False)
    direct = functools.partial(fastnet.FastBackend, table_budget_bytes=0)
    off = Simulator(deployment=on.deployment, backend=direct, record_trajectory=False)
    assert on.backend.uses_power_table and not off.backend.uses_power_table
    rng = np.random.default_rng(0)
    on.reset(seed=1)
    off.reset(seed=1)
    for _ in range(100):
        act = rng.integers(0, 7, on.n_uavs)
        a, b = on.step(act), off.step(act)
        assert np.array_equal(a.served, b.served)
        np.testing.assert_allclose(on.backend.power, off.backend.power, rtol=1e-13)


@pytest.mark.parametrize("name", ["paper", "urban", "silent", "shadowed"])
def test_fast_tbs_rate_loss_equals_reference(name):
    if name == "silent":
        cfg = preset("paper").with_overrides({"channel.out_of_range_uavs": "silent"})
    elif name == "shadowed":
        cfg = preset("urban").with_overrides({"channel.a2g_shadowing": "uma_av", **_ABOVE_300_M})
    else:
        cfg = preset(name)
    fast, ref = _pair(cfg, 2)
    for seed in range(3):
        fast.reset(seed=seed)
        ref.reset(seed=seed)
        a, b = fast.tbs_rate_loss(), ref.tbs_rate_loss()
        assert a["mean_loss_fraction"] == pytest.approx(b["mean_loss_fraction"], rel=1e-9)
        assert a["sum_rate_loss_bps"] == pytest.approx(b["sum_rate_loss_bps"], rel=1e-9)
        assert a["served_lost"] == b["served_lost"]


def test_silent_uavs_beyond_range_add_no_interference():
    cfg = preset("paper").with_overrides({"channel.out_of_range_uavs": "silent"})
    loud = Simulator(preset("paper"), 0, record_trajectory=False)
    quiet = Simulator(cfg, 0, record_trajectory=False)
    pos = loud.fixed_start
    loud.set_positions(pos)
    quiet.set_positions(pos)
    d2 = loud.backend.state.dist2
    far = d2 > cfg.uav.coverage_m**2
    assert far.any() and (~far).any()
    assert (quiet.backend.power[far] == 0).all()
    np.testing.assert_array_equal(quiet.backend.power[~far], loud.backend.power[~far])


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n_users=st.integers(20, 250),
    method=st.sampled_from(["birch", "region"]),
    on_grid=st.booleans(),
    far=st.sampled_from(["interfere", "silent"]),
    shadow=st.sampled_from(["off", "uma_av"]),
    seed=st.integers(0, 10_000),
)
def test_row_free_evaluation_equals_rows_and_reference(n_users, method, on_grid, far, shadow, seed):
    """evaluate_at (the batched step's evaluation, no power rows) gives the rows' exact outcome."""
    cfg = preset("paper").with_overrides(
        {
            "users.n_users": n_users,
            "clustering.method": method,
            "users.on_grid": on_grid,
            "channel.out_of_range_uavs": far,
            "channel.a2g_shadowing": shadow,
            **_ABOVE_300_M,
        }
    )
    fast, ref = _pair(cfg, seed)
    st_ = fast.backend.state
    n, t = st_.power.shape
    rng = np.random.default_rng(seed)
    for _ in range(8):
        pos = np.ascontiguousarray(fast.sample_start(rng), dtype=np.int64)
        served, assoc, rewards = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        r_sys = fastnet.evaluate_at(st_.model, pos, served, assoc, rewards)
        power, dist2 = np.zeros((n, t)), np.zeros((n, t))
        refresh_rows(st_.model, pos, power, dist2)
        s2, a2, r2 = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        r_rows = fastnet.evaluate(st_.model, power, dist2, s2, a2, r2, pos)
        assert np.array_equal(served, s2) and np.array_equal(assoc, a2)
        assert np.array_equal(rewards, r2) and r_sys == r_rows
        ref.set_positions(pos)
        assert np.array_equal(served, ref.served)  # the readable reference, independently
