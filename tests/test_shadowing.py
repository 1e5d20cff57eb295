"""Spatially correlated shadowing (Gudmundson's exp(-d / d_corr)) and the layout's LoS states:
the empirical correlation and the marginal std against their definitions, reproducibility from
the layout's seed, and the drawn TBS-UE losses rebuilt by hand from the standard's formulas."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.radio import g2g_3gpp, shadowing, tr38901
from uavrl.radio.links import tbs_power_w
from uavrl.world.scenario import make_scenario


def _lag_correlation(f, di, dj):
    a = f[:, max(0, -di) : f.shape[1] - max(0, di), max(0, -dj) : f.shape[2] - max(0, dj)]
    b = f[:, max(0, di) :, max(0, dj) :][:, : a.shape[1], : a.shape[2]]
    return float(np.mean([np.corrcoef(x.ravel(), y.ravel())[0, 1] for x, y in zip(a, b)]))


@pytest.fixture(scope="module")
def fields():
    # 4 fields of 400 x 400 nodes, 10 m apart, d_corr = 50 m: about 6400 correlation areas each
    return shadowing.exponential_fields(4, 400, 400, 10.0, 50.0, np.random.default_rng(11))


@pytest.mark.parametrize(("di", "dj"), [(1, 0), (0, 2), (5, 0), (0, 10), (3, 4), (7, 7)])
def test_empirical_correlation_is_exp_minus_d_over_d_corr(fields, di, dj):
    # tolerance 0.03: the sampling error of a correlation over ~25 000 correlation areas is ~0.01
    d = 10.0 * math.hypot(di, dj)
    assert _lag_correlation(fields, di, dj) == pytest.approx(math.exp(-d / 50.0), abs=0.03)


def test_marginal_std_is_one_and_mean_zero(fields):
    # within 3 %: the std of the mean of a field over ~6400 correlation areas is ~0.012
    assert fields.std(axis=(1, 2)) == pytest.approx(np.ones(4), abs=0.03)
    assert abs(fields.mean()) < 0.03


def _cfg(**over):
    base = {
        "channel.g2g_model": "tr38901_uma",
        "channel.g2g_fading": "drawn",
        "tbs.height_m": 25.0,
        "tbs.cell_size_m": 1000.0,
        "tbs.coverage_m": 500.0,
        "tbs.states": (1, 1, 1, 1),
        "users.n_users": 4000,
    }
    base.update(over)
    return preset("paper").with_overrides(base)


def test_drawn_losses_rebuilt_by_hand_from_the_fields():
    scen = make_scenario(_cfg(), 3)
    record = g2g_3gpp.record_from_config(scen.config, g2g_3gpp.UMA)
    pl = g2g_3gpp.layout_path_loss_db(record, scen)
    state = shadowing.world_fields(scen, 1, 4, 50.0)
    sf_los = shadowing.world_fields(scen, 2, 4, 37.0)
    sf_nlos = shadowing.world_fields(scen, 3, 4, 50.0)
    for j in range(4):
        for m in (0, 17, 999, 3999):
            x, y = scen.users_xy_m[m]
            d2 = max(math.hypot(x - scen.tbs_xy_m[j, 0], y - scen.tbs_xy_m[j, 1]), 10.0)
            z = state.at(j, scen.users_xy_m[m])
            u = 0.5 * (1 + math.erf(z / math.sqrt(2)))
            if u < tr38901.uma_los_probability(d2, 1.5):
                expect = tr38901.uma_los_db(d2, 25, 1.5, 2.0) + 4.0 * sf_los.at(j, scen.users_xy_m[m])
            else:
                expect = tr38901.uma_nlos_db(d2, 25, 1.5, 2.0) + 6.0 * sf_nlos.at(j, scen.users_xy_m[m])
            assert pl[j, m] == pytest.approx(expect, abs=1e-9)


def test_los_fraction_follows_the_los_probability_and_shadowing_has_sigma():
    scen = make_scenario(_cfg(), 5)
    record = g2g_3gpp.record_from_config(scen.config, g2g_3gpp.UMA)
    pl = g2g_3gpp.layout_path_loss_db(record, scen)
    d2 = np.maximum(
        np.hypot(*(scen.users_xy_m[None, :, :] - scen.tbs_xy_m[:, None, :]).transpose(2, 0, 1)), 10.0
    )
    los = np.vectorize(tr38901.uma_los_db)(d2, 25.0, 1.5, 2.0)
    nlos = np.vectorize(tr38901.uma_nlos_db)(d2, 25.0, 1.5, 2.0)
    p = np.vectorize(tr38901.uma_los_probability)(d2, 1.5)
    # where the two formulas differ by > 24 dB a link's state shows in its loss (a LoS link passes
    # the midpoint at z > 3, 0.1 %; an NLoS link at z < -2, 2 %: within the tolerances below)
    clear = (nlos - los) > 24.0
    is_los = np.abs(pl - los) < np.abs(pl - nlos)
    # 16 000 links, but the states are correlated over 50 m: allow 0.05 on the LoS fraction
    assert is_los[clear].mean() == pytest.approx(p[clear].mean(), abs=0.05)
    z_los = (pl - los)[is_los & clear] / 4.0
    z_nlos = (pl - nlos)[~is_los & clear] / 6.0
    assert z_nlos.std() == pytest.approx(1.0, abs=0.1) and abs(z_nlos.mean()) < 0.15
    assert z_los.size > 50


def test_shadowing_is_part_of_the_layout_reproducible_and_fixed():
    cfg = _cfg(**{"users.n_users": 400, "tbs.states": (0, 1, 1, 0)})
    a = make_scenario(cfg, 2)
    b = make_scenario(cfg, 2)
    c = make_scenario(cfg, 4)
    pa = tbs_power_w(a)
    np.testing.assert_array_equal(pa, tbs_power_w(b))
    np.testing.assert_array_equal(pa, tbs_power_w(a))  # asked again within an episode
    assert not np.array_equal(pa, tbs_power_w(c))
    # a scenario holding some of the UEs gets the same values at the same positions
    keep = np.arange(0, a.n_users, 7)
    only = dataclasses.replace(a, users_xy_m=a.users_xy_m[keep], user_home_tbs=a.user_home_tbs[keep])
    np.testing.assert_array_equal(tbs_power_w(only), pa[:, keep])
    # the mean model is the deterministic one, and differs
    mean = tbs_power_w(dataclasses.replace(a, config=cfg.with_overrides({"channel.g2g_fading": "mean"})))
    assert not np.array_equal(mean, pa)


def test_drawn_needs_a_3gpp_model():
    cfg = preset("paper").with_overrides({"channel.g2g_fading": "drawn"})
    from uavrl.engine.simulator import Simulator

    with pytest.raises(ConfigError, match="g2g_fading"):
        Simulator(cfg, 0)


@pytest.mark.parametrize("task", ["urban-3gpp-v1", "city-urban-voice"])
def test_every_backend_serves_the_same_ues_as_the_reference_on_the_new_tasks(task):
    from uavrl.engine.simulator import Simulator
    from uavrl.tasks.registry import get_task

    cfg = get_task(task).config(0).with_overrides({"uav.battery_steps": 40})
    fast = Simulator(cfg, 1000, record_trajectory=False)
    ref = Simulator(deployment=fast.deployment, backend="reference", record_trajectory=False)
    spatial = Simulator(deployment=fast.deployment, backend="spatial", record_trajectory=False)
    rng = np.random.default_rng(0)
    for sim in (fast, ref, spatial):
        sim.reset(seed=0)
    for _ in range(40):
        a = rng.integers(0, 7, fast.n_uavs)
        out = [sim.step(a) for sim in (fast, ref, spatial)]
        for other in out[1:]:
            np.testing.assert_array_equal(out[0].served, other.served)
            assert out[0].system_reward == pytest.approx(other.system_reward, abs=1e-12)
        if fast.done:
            break
