"""Shadowing on the UAV-UE link (channel.a2g_shadowing): TR 36.777 Table B-3's sigmas by hand, the
draw's statistics (mean 0, unit variance, correlation exp(-d / d_corr) along a link's UAV offset),
losses rebuilt by hand from the fields, the layout's seed, and the refusals. The fast path against
the readable reference is in tests/test_fast.py and tests/test_batched.py (the same option)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.radio import a2g_shadowing, tr36777
from uavrl.radio.models import a2g_model
from uavrl.world.scenario import make_scenario

EX = {"channel.outside_validity": "extrapolate"}


def _cfg(**over):
    base = {"channel.a2g_shadowing": "uma_av", "users.n_users": 300, "uav.altitude_max_m": 300.0}
    return preset("urban").with_overrides({**base, **over})


def test_table_b3_sigmas_by_hand():
    # UMa-AV LoS 4.64 exp(-0.0066 h): 2.39819 dB at 100 m, 0.64064 dB at 300 m; NLoS 6 dB
    assert a2g_shadowing.sigma_los_db("uma_av", 100.0) == pytest.approx(2.39819, abs=1e-5)
    assert a2g_shadowing.sigma_los_db("uma_av", 300.0) == pytest.approx(0.64064, abs=1e-5)
    # UMi-AV LoS max(5 exp(-0.01 h), 2): 3.03265 dB at 50 m, the 2 dB floor at 100 m; NLoS 8 dB
    assert a2g_shadowing.sigma_los_db("umi_av", 50.0) == pytest.approx(3.03265, abs=1e-5)
    assert a2g_shadowing.sigma_los_db("umi_av", 100.0) == 2.0
    # RMa-AV LoS 4.2 exp(-0.0046 h): 2.65139 dB at 100 m; NLoS 6 dB
    assert a2g_shadowing.sigma_los_db("rma_av", 100.0) == pytest.approx(2.65139, abs=1e-5)
    assert [a2g_shadowing.sigma_nlos_db(m) for m in ("uma_av", "umi_av", "rma_av")] == [6.0, 8.0, 6.0]
    # the same as the backhaul's compiled Table B-3 in the aerial band
    for mode, s in (("uma_av", tr36777.UMA), ("umi_av", tr36777.UMI), ("rma_av", tr36777.RMA)):
        for h in (40.0, 120.0, 299.0):
            assert a2g_shadowing.sigma_los_db(mode, h) == pytest.approx(
                tr36777.sigma_los_db(s, 500.0, 25.0, h, 2.0), rel=1e-12
            )
            assert a2g_shadowing.sigma_nlos_db(mode) == tr36777.sigma_nlos_db(s, h)


@pytest.mark.parametrize("d_corr", [50.0, 100.0])
def test_the_draw_is_unit_gaussian_with_gudmundson_correlation(d_corr):
    """Every field of the layout's bank: mean 0, variance 1, and the correlation between nodes d
    apart (along x, y and the diagonal) within 0.03 of exp(-d / d_corr) (sampling error ~0.01)."""
    cfg = _cfg(**{"channel.a2g_shadowing_corr_m": d_corr})
    sc = make_scenario(cfg, 5)
    u_los, z, offsets = a2g_shadowing.layout_draw(sc)
    step = cfg.uav.grid_cell_m
    x = z.astype(np.float64)
    assert x.shape == (a2g_shadowing.BANK, a2g_shadowing.NODES, a2g_shadowing.NODES)
    assert abs(x.mean()) < 0.03
    assert abs(x.std() - 1.0) < 0.03
    for lag in (1, 2, 3, 5):
        for dx, dy in ((lag, 0), (0, lag), (lag, lag)):
            corr = float((x * np.roll(x, (-dx, -dy), axis=(1, 2))).mean() / x.var())
            assert corr == pytest.approx(math.exp(-math.hypot(dx, dy) * step / d_corr), abs=0.03)
    # the LoS state: uniform numbers (Phi of a field with the same correlation)
    u = u_los.astype(np.float64)
    for p in (0.1, 0.5, 0.9):
        assert (u < p).mean() == pytest.approx(p, abs=0.02)
    # per-UE offsets cover the bank and the torus
    assert offsets.shape == (sc.n_users, 3)
    assert set(np.unique(offsets[:, 0])) == set(range(a2g_shadowing.BANK))
    assert offsets[:, 1:].min() >= 0 and offsets[:, 1:].max() < a2g_shadowing.NODES


def test_a_links_loss_moves_with_the_uav_as_gudmundsons():
    """One UE, the UAV at every node of a 60 x 60 block about it at 200 m: the shadowing, (loss -
    FSPL - eta of the drawn group) / sigma of the group, is unit Gaussian and correlated
    exp(-d / 50 m) along the UAV's offset (within 0.1: one link's window of ~600 correlation areas)."""
    cfg = _cfg()
    sc = make_scenario(cfg, 2)
    record = a2g_model(cfg).record(cfg)
    cell = cfg.uav.grid_cell_m
    ue = sc.users_xy_m[7]
    n = 60
    q = np.round(ue / cell).astype(int)
    ix, iy = np.meshgrid(np.arange(n) + q[0] - n // 2, np.arange(n) + q[1] - n // 2, indexing="ij")
    h = 200.0
    uav = np.stack([ix.ravel() * cell, iy.ravel() * cell, np.full(n * n, h)], axis=1)
    loss = a2g_shadowing.path_loss_db(record, sc, uav)[:, 7].reshape(n, n)
    d = np.sqrt((uav[:, 0] - ue[0]) ** 2 + (uav[:, 1] - ue[1]) ** 2 + (h - cfg.users.height_m) ** 2)
    fspl = (20 * np.log10(4 * np.pi * cfg.channel.carrier_frequency_hz * d / 299_792_458.0)).reshape(n, n)
    excess = loss - fspl
    s_los, s_nlos = a2g_shadowing.sigma_los_db("uma_av", h), 6.0
    # the group is the one whose standardised shadowing is the field: both groups give the same x
    x_los = (excess - record.eta_los_db) / s_los
    x_nlos = (excess - record.eta_nlos_db) / s_nlos
    u_los, z, offsets = a2g_shadowing.layout_draw(sc)
    k, ox, oy = offsets[7]
    fx = (ix - q[0] + ox) % a2g_shadowing.NODES
    fy = (iy - q[1] + oy) % a2g_shadowing.NODES
    field = z[k, fx, fy].astype(np.float64)
    is_los = np.isclose(x_los, field, atol=1e-9)
    assert np.all(is_los | np.isclose(x_nlos, field, atol=1e-9))  # every link is one of the two groups
    assert 0.1 < is_los.mean() < 0.95  # both groups occur
    assert abs(field.mean()) < 0.25 and abs(field.std() - 1.0) < 0.2
    for lag in (1, 2, 3):
        c = np.corrcoef(field[:-lag].ravel(), field[lag:].ravel())[0, 1]
        assert c == pytest.approx(math.exp(-lag * cell / 50.0), abs=0.1)


def test_losses_rebuilt_by_hand_from_the_fields():
    cfg = _cfg()
    sc = make_scenario(cfg, 3)
    r = a2g_model(cfg).record(cfg)
    u_los, z, offsets = a2g_shadowing.layout_draw(sc)
    cell = cfg.uav.grid_cell_m
    uav = np.array([[1000.0, 1200.0, 100.0], [3000.0, 2600.0, 240.0], [5200.0, 5200.0, 300.0]])
    loss = a2g_shadowing.path_loss_db(r, sc, uav)
    rng = np.random.default_rng(0)
    checked = {True: 0, False: 0}
    for m in rng.choice(sc.n_users, 60, replace=False):
        for n in range(3):
            x, y = sc.users_xy_m[m]
            k, ox, oy = offsets[m]
            fx = (int(round(uav[n, 0] / cell)) - int(round(x / cell)) + ox) % 256
            fy = (int(round(uav[n, 1] / cell)) - int(round(y / cell)) + oy) % 256
            dz = uav[n, 2] - 1.5
            d = math.sqrt((uav[n, 0] - x) ** 2 + (uav[n, 1] - y) ** 2 + dz * dz)
            theta = math.degrees(math.asin(dz / d))
            p_los = 1.0 / (1.0 + 9.61 * math.exp(-0.16 * (theta - 9.61)))  # urban a, b
            los = float(u_los[k, fx, fy]) < p_los
            sigma = 4.64 * math.exp(-0.0066 * uav[n, 2]) if los else 6.0
            eta = 1.0 if los else 20.0  # urban eta_LoS, eta_NLoS
            fspl = 20 * math.log10(4 * math.pi * 2.0e9 * d / 299_792_458.0)
            assert loss[n, m] == pytest.approx(fspl + eta + sigma * float(z[k, fx, fy]), abs=1e-9)
            checked[los] += 1
    assert checked[True] and checked[False]


def test_the_shadowing_is_the_layouts_held_through_the_episode():
    cfg = _cfg()
    a = Simulator(cfg, 4, record_trajectory=False)
    b = Simulator(cfg, 4, record_trajectory=False)
    other = Simulator(cfg, 9, record_trajectory=False)
    off = Simulator(cfg.with_overrides({"channel.a2g_shadowing": "off"}), 4, record_trajectory=False)
    pos = a.fixed_start
    rows = []
    for sim in (a, b, off):
        sim.set_positions(pos)
        rows.append(np.array(sim.backend.power))
    np.testing.assert_array_equal(rows[0], rows[1])  # same layout, same shadowing
    assert not np.allclose(rows[0], rows[2], rtol=1e-3)  # shadowing changes the powers
    # a UAV that leaves a node and comes back finds the same power there (held fixed)
    a.reset(seed=0)
    before = np.array(a.backend.power)
    a.step(np.full(a.n_uavs, 0))
    a.step(np.full(a.n_uavs, 1))  # the opposite move
    moved_back = np.array_equal(a.positions, a.fixed_start)
    if moved_back:
        np.testing.assert_array_equal(np.array(a.backend.power), before)
    ua = a2g_shadowing.layout_draw(a.scenario)[1]
    uo = a2g_shadowing.layout_draw(other.scenario)[1]
    assert not np.array_equal(ua, uo)  # another layout, other fields


def test_refusals_name_the_field():
    with pytest.raises(ConfigError, match="a2g_shadowing"):
        Simulator(_cfg(**{"channel.a2g_model": "free_space"}), 0, record_trajectory=False)
    with pytest.raises(ConfigError, match=r"altitude.*300"):  # Table B-3 stops at 300 m
        Simulator(_cfg(**{"uav.altitude_max_m": 500.0}), 0, record_trajectory=False)
    Simulator(_cfg(**{"uav.altitude_max_m": 500.0, **EX}), 0, record_trajectory=False)  # extrapolated
    with pytest.raises(ConfigError, match="spatial"):
        Simulator(_cfg(), 0, backend="spatial", record_trajectory=False)
    with pytest.raises(ConfigError, match="changes during an episode"):
        Simulator(_cfg(**{"mobility.user_model": "random_waypoint"}), 0, record_trajectory=False)
    with pytest.raises(ConfigError, match="a2g_shadowing"):
        preset("urban").with_overrides({"channel.a2g_shadowing": "uma"})
