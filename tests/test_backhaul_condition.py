"""TR 36.777 in the step (channel.backhaul_model): a UAV whose TBS backhaul is below
channel.backhaul_threshold_db serves nobody. The backhaul SNR and SINR by hand from Tables B-1 and
B-2, the condition's effect on the served counts, fast == reference with it on, and the outage of
the best link after shadowing (prod_j P_out,j) by hand from Table B-3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.radio import backhaul

LG = math.log10
NOISE_DBM = -174 + 10 * LG(180e3)  # over the 180 kHz of channel.bandwidth_hz


def _uma_av_mean_loss(d2d: float, h: float, fc: float = 2.0) -> float:
    """Tables B-1 and B-2, UMa-AV 22.5-100 m, the base station at 25 m (by hand)."""
    d1, p1 = max(460 * LG(h) - 700, 18), 4300 * LG(h) - 3800
    p = 1.0 if d2d <= d1 else d1 / d2d + math.exp(-d2d / p1) * (1 - d1 / d2d)
    d = math.hypot(d2d, 25.0 - h)
    los = 28 + 22 * LG(d) + 20 * LG(fc)
    nlos = -17.5 + (46 - 7 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    return p * los + (1 - p) * nlos


def _cfg(**over):
    base = {"channel.backhaul_model": "uma_av", "uav.altitude_max_m": 300.0}
    return preset("urban-3gpp").with_overrides({**base, **over})


def test_backhaul_snr_and_sinr_by_hand():
    # UMa-AV at 100 m, 1 km: d1 = 220 m, p1 = 4800 m, Pr_LOS = 0.22 + e^(-1/4.8) 0.78 = 0.85331;
    # PL_LoS 100.047 dB, PL_NLoS 117.002 dB, mean 102.535 dB; SNR = 46 - 102.535 + 121.447 = 64.91 dB
    assert _uma_av_mean_loss(1000.0, 100.0) == pytest.approx(102.535, abs=1e-3)
    cfg = _cfg()
    tbs = np.array([[0.0, 0.0], [3000.0, 0.0], [0.0, 1000.0]])
    working = np.array([True, True, False])  # the third (1 km from the UAV too) is crashed
    uav = np.array([[1000.0, 0.0, 100.0]])
    snr = backhaul.uav_backhaul_db(cfg, tbs, working, uav)
    assert snr[0] == pytest.approx(46.0 - 102.535 - NOISE_DBM, abs=1e-3)
    assert snr[0] == pytest.approx(64.912, abs=1e-3)
    # SINR: TBS 1 (2 km away) interferes: 10 log10(10^(-L1/10) / (10^(-L2/10) + N / P_t))
    sinr = backhaul.uav_backhaul_db(
        cfg.with_overrides({"channel.backhaul_interference": "tbs"}), tbs, working, uav
    )
    l1, l2 = _uma_av_mean_loss(1000.0, 100.0), _uma_av_mean_loss(2000.0, 100.0)
    want = 10 * LG(10 ** (-l1 / 10) / (10 ** (-l2 / 10) + 10 ** ((NOISE_DBM - 46.0) / 10)))
    assert sinr[0] == pytest.approx(want, abs=1e-9)
    assert 5.0 < sinr[0] < 15.0  # the aerial UAV sees the far TBS almost as well as the near one
    # a TBS beyond Table B-2's 4 km is no candidate: none left, no backhaul
    far = backhaul.uav_backhaul_db(cfg, [[0.0, 0.0]], [True], [[4500.0, 0.0, 100.0]])
    assert far[0] == -np.inf
    # the node table is the same numbers
    table = backhaul.node_backhaul_db(cfg, tbs, working, (50, 0), (1, 1), [100.0])
    assert table[0, 0, 0] == pytest.approx(snr[0], abs=1e-12)  # node (50, 0) x 20 m = (1000, 0)


def test_a_uav_without_backhaul_serves_nobody():
    over = {"channel.backhaul_interference": "tbs", "channel.backhaul_threshold_db": 3.0}
    on = Simulator(_cfg(**over), 3, record_trajectory=False)
    off = Simulator(
        preset("urban-3gpp").with_overrides({"uav.altitude_max_m": 300.0}), 3, record_trajectory=False
    )
    model = on.backend.model
    assert 0.05 < model.backhaul_ok.mean() < 0.95  # the condition binds somewhere, not everywhere
    rng = np.random.default_rng(0)
    cut = kept = 0
    for _ in range(40):
        pos = on.sample_start(rng)
        on.set_positions(pos)
        off.set_positions(pos)
        xyz = on.grid.position_m(pos)
        sc = on.scenario
        ok = backhaul.uav_backhaul_db(on.config, sc.tbs_xy_m, sc.tbs_working, xyz) >= 3.0
        np.testing.assert_array_equal(on.served[~ok], 0)
        np.testing.assert_array_equal(on.served[ok], off.served[ok])  # everyone else as before
        cut += int((~ok & (off.served > 0)).sum())
        kept += int(ok.sum())
    assert cut > 0 and kept > 0


def test_fast_equals_reference_with_the_backhaul_condition():
    from test_fast import _pair, _run_both

    for thr, inter in ((3.0, "tbs"), (66.0, "none")):
        cfg = _cfg(
            **{
                "channel.backhaul_threshold_db": thr,
                "channel.backhaul_interference": inter,
                "users.n_users": 300,
                "uav.battery_steps": 40,
            }
        )
        fast, ref = _pair(cfg, 5)
        _run_both(fast, ref, 2, 40)


def test_the_planner_and_ego_observation_know_the_condition():
    from uavrl.engine.observation import observe
    from uavrl.tasks.planner import plan

    cfg = _cfg(**{"channel.backhaul_interference": "tbs", "channel.backhaul_threshold_db": 3.0})
    sim = Simulator(cfg, 3, record_trajectory=False)
    found = plan(sim, restarts=1)
    sim.set_positions(found.positions)
    assert int(sim.served.sum()) == found.served  # the plan's count is the step's
    xyz = sim.grid.position_m(found.positions)
    ok = backhaul.uav_backhaul_db(sim.config, sim.scenario.tbs_xy_m, sim.scenario.tbs_working, xyz) >= 3.0
    assert ok[sim.served > 0].all()
    obs = observe(sim, "ego")
    assert np.isfinite(obs).all()


def test_best_link_outage_is_the_product_of_the_links_by_hand():
    cfg = preset("realistic-power").with_overrides({"tbs.height_m": 25.0})
    tbs = np.array([[0.0, 0.0], [1500.0, 0.0], [0.0, 900.0]])
    working = np.array([True, True, False])
    h = 150.0  # UMa-AV above 100 m: LoS for sure, sigma_LoS = 4.64 exp(-0.99) = 1.7241 dB
    uav = np.array([[600.0, 0.0, h]])
    s = 4.64 * math.exp(-0.0066 * h)
    assert s == pytest.approx(1.7241, abs=1e-4)
    budget = 46.0 - NOISE_DBM

    def phi(x):
        return 0.5 * (1 + math.erf(x / math.sqrt(2)))

    for thr in (66.0, 68.0, 70.0):
        p = 1.0
        for d2d in (600.0, 900.0):  # the two working TBSs (the crashed one is no link)
            los = 28 + 22 * LG(math.hypot(d2d, h - 25.0)) + 20 * LG(2.0)
            p *= phi((thr - (budget - los)) / s)
        got = backhaul.best_link_outage(cfg, "uma-av", tbs, working, uav, thr)
        assert got[0] == pytest.approx(p, abs=1e-12)
        single = backhaul.backhaul_outage(cfg, "uma-av", tbs, working, uav, thr)
        assert got[0] <= single[0]  # a second link can only help
    assert backhaul.best_link_outage(cfg, "uma-av", tbs, [False, False, False], uav, 0.0).tolist() == [1.0]


def test_refusals_name_the_field():
    with pytest.raises(ConfigError, match=r"UAV height.*300"):  # the paper flies to 500 m
        Simulator(_cfg(**{"uav.altitude_max_m": 500.0}), 0, record_trajectory=False)
    with pytest.raises(ConfigError, match="tbs.height_m"):  # UMa-AV's base station is at 25 m
        Simulator(_cfg(**{"tbs.height_m": 30.0, "channel.g2g_model": "two_ray"}), 0, record_trajectory=False)
    with pytest.raises(ConfigError, match="spatial"):
        Simulator(_cfg(), 0, backend="spatial", record_trajectory=False)
    with pytest.raises(ConfigError, match="backhaul_model"):
        Simulator(_cfg(**{"mobility.user_model": "random_waypoint"}), 0, record_trajectory=False)
    with pytest.raises(ConfigError, match="backhaul_threshold_db"):
        _cfg(**{"channel.backhaul_threshold_db": 1000.0})


def test_urban_3gpp_v2_runs_both_options_within_the_annexs_ranges():
    from uavrl.tasks.registry import get_task, make_simulator

    v1, v2 = get_task("urban-3gpp-v1"), get_task("urban-3gpp-v2")
    assert v2.track == "standard" and v1.spec_hash() != v2.spec_hash()
    cfg = v2.config(0)
    assert cfg.channel.outside_validity == "error"  # no extrapolation: Table B-3's 300 m ceiling holds
    assert cfg.uav.altitude_max_m == 300.0
    sim = make_simulator(v2, 1000, split="eval")
    model = sim.backend.model
    assert model.shadow.on and model.params.backhaul
    assert 0.05 < model.backhaul_ok.mean() < 0.95
