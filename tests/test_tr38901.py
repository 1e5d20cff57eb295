"""TR 38.901 Tables 7.4.1-1 / 7.4.2-1 (UMa, UMi-Street Canyon, RMa): every formula against numbers
computed here by hand from the table, and against Sionna's implementation (a test-only oracle,
skipped where it is not installed); the G2G models through the config, and their ranges."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.radio import g2g_3gpp, tr38901
from uavrl.radio import models as channel_models

LG = math.log10


def d3(d2d, h_bs, h_ut):
    return math.hypot(d2d, h_bs - h_ut)


# ----------------------------------------------------------------------------- by hand
def test_uma_breakpoint_and_both_sides_by_hand():
    # d'_BP = 4 (25 - 1)(1.5 - 1) 2e9 / 3e8 = 320 m
    assert tr38901.uma_breakpoint_m(25.0, 1.5, 2.0) == pytest.approx(320.0, rel=1e-12)
    near = 28.0 + 22.0 * LG(d3(100, 25, 1.5)) + 20.0 * LG(2.0)
    assert tr38901.uma_los_db(100.0, 25.0, 1.5, 2.0) == pytest.approx(near, abs=1e-9)
    far = 28.0 + 40.0 * LG(d3(1000, 25, 1.5)) + 20.0 * LG(2.0) - 9.0 * LG(320.0**2 + 23.5**2)
    assert tr38901.uma_los_db(1000.0, 25.0, 1.5, 2.0) == pytest.approx(far, abs=1e-9)
    # PL1 and PL2 meet at the breakpoint to within a few tenths of a dB (the table's design)
    a = tr38901.uma_los_db(319.999, 25.0, 1.5, 2.0)
    b = tr38901.uma_los_db(320.001, 25.0, 1.5, 2.0)
    assert abs(a - b) < 0.5


def test_uma_nlos_by_hand_and_a_textbook_number():
    # 1 km at 2 GHz: 13.54 + 39.08 log10(1000.28) + 20 log10 2 = 136.8 dB, above the LoS 108.5 dB
    nlos = 13.54 + 39.08 * LG(d3(1000, 25, 1.5)) + 20 * LG(2.0)
    assert nlos == pytest.approx(136.8, abs=0.05)
    assert tr38901.uma_nlos_db(1000.0, 25.0, 1.5, 2.0) == pytest.approx(nlos, abs=1e-9)
    # the -0.6 (hUT - 1.5) term: a 11.5 m UE gains 6 dB on the NLoS formula (at 3 km, where it binds)
    d = 3000.0
    expect = 13.54 + 39.08 * LG(d3(d, 25, 11.5)) + 20 * LG(2.0) - 6.0
    assert tr38901.uma_nlos_db(d, 25.0, 11.5, 2.0) == pytest.approx(expect, abs=1e-9)
    # the max: NLoS is never below LoS
    for d in (11.0, 50.0, 300.0, 2000.0, 4900.0):
        assert tr38901.uma_nlos_db(d, 25.0, 1.5, 3.5) >= tr38901.uma_los_db(d, 25.0, 1.5, 3.5)


def test_umi_by_hand():
    # d'_BP = 4 (10 - 1)(1.5 - 1) 3.5e9 / 3e8 = 210 m
    assert tr38901.uma_breakpoint_m(10.0, 1.5, 3.5) == pytest.approx(210.0, rel=1e-12)
    near = 32.4 + 21 * LG(d3(150, 10, 1.5)) + 20 * LG(3.5)
    assert tr38901.umi_los_db(150.0, 10.0, 1.5, 3.5) == pytest.approx(near, abs=1e-9)
    far = 32.4 + 40 * LG(d3(800, 10, 1.5)) + 20 * LG(3.5) - 9.5 * LG(210.0**2 + 8.5**2)
    assert tr38901.umi_los_db(800.0, 10.0, 1.5, 3.5) == pytest.approx(far, abs=1e-9)
    nlos = 35.3 * LG(d3(800, 10, 1.5)) + 22.4 + 21.3 * LG(3.5) - 0.0
    assert tr38901.umi_nlos_db(800.0, 10.0, 1.5, 3.5) == pytest.approx(max(far, nlos), abs=1e-9)


def test_rma_by_hand():
    h, w, fc = 5.0, 20.0, 2.0
    # d_BP = 2 pi 35 1.5 2e9 / 3e8 = 2199.1 m
    dbp = 2 * math.pi * 35 * 1.5 * 2e9 / 3e8
    assert tr38901.rma_breakpoint_m(35.0, 1.5, fc) == pytest.approx(dbp, rel=1e-12)
    assert dbp == pytest.approx(2199.11, abs=0.01)

    def pl1(d):
        return (
            20 * LG(40 * math.pi * d * fc / 3)
            + min(0.03 * h**1.72, 10) * LG(d)
            - min(0.044 * h**1.72, 14.77)
            + 0.002 * LG(h) * d
        )

    d = d3(1000, 35, 1.5)
    assert tr38901.rma_los_db(1000.0, 35.0, 1.5, fc, h) == pytest.approx(pl1(d), abs=1e-9)
    d = d3(4000, 35, 1.5)
    assert tr38901.rma_los_db(4000.0, 35.0, 1.5, fc, h) == pytest.approx(
        pl1(dbp) + 40 * LG(d / dbp), abs=1e-9
    )
    d = d3(3000, 35, 1.5)
    nlos = (
        161.04
        - 7.1 * LG(w)
        + 7.5 * LG(h)
        - (24.37 - 3.7 * (h / 35) ** 2) * LG(35)
        + (43.42 - 3.1 * LG(35)) * (LG(d) - 3)
        + 20 * LG(fc)
        - (3.2 * LG(11.75 * 1.5) ** 2 - 4.97)
    )
    los = tr38901.rma_los_db(3000.0, 35.0, 1.5, fc, h)
    assert tr38901.rma_nlos_db(3000.0, 35.0, 1.5, fc, h, w) == pytest.approx(max(los, nlos), abs=1e-9)
    assert tr38901.rma_sigma_los_db(2000.0, 35.0, 1.5, fc) == 4.0
    assert tr38901.rma_sigma_los_db(2300.0, 35.0, 1.5, fc) == 6.0


def test_los_probabilities_by_hand():
    assert tr38901.uma_los_probability(18.0, 1.5) == 1.0
    assert tr38901.uma_los_probability(100.0, 1.5) == pytest.approx(
        0.18 + math.exp(-100 / 63) * 0.82, abs=1e-12
    )
    # C'(20 m) = 0.7^1.5; the factor 1 + C' 5/4 (d/100)^3 exp(-d/150) at 200 m
    base = 0.09 + math.exp(-200 / 63) * 0.91
    factor = 1 + 0.7**1.5 * 1.25 * 8 * math.exp(-200 / 150)
    assert tr38901.uma_los_probability(200.0, 20.0) == pytest.approx(base * factor, abs=1e-12)
    assert tr38901.umi_los_probability(100.0, 1.5) == pytest.approx(
        0.18 + math.exp(-100 / 36) * 0.82, abs=1e-12
    )
    assert tr38901.rma_los_probability(10.0) == 1.0
    assert tr38901.rma_los_probability(1010.0) == pytest.approx(math.exp(-1.0), abs=1e-12)


def test_the_compiled_functions_equal_their_python_source():
    rng = np.random.default_rng(3)
    for d in rng.uniform(10, 5000, 20):
        for fn, args in (
            (tr38901.uma_nlos_db, (d, 25.0, 1.5, 2.0)),
            (tr38901.umi_nlos_db, (d, 10.0, 1.5, 2.0)),
            (tr38901.rma_nlos_db, (d, 35.0, 1.5, 2.0, 5.0, 20.0)),
            (tr38901.uma_los_probability, (d, 17.0)),
        ):
            assert fn(*args) == pytest.approx(fn.py_func(*args), rel=1e-13)


# ----------------------------------------------------------------------------- Sionna as the oracle
class _Stub:
    """The attributes Sionna's scenario methods read, for one BS and a row of UTs."""

    def __init__(self, torch, d2d, h_bs, h_ut, fc_hz, los, **extra):
        t = torch.tensor
        self.dtype, self.device = torch.float64, "cpu"
        self.batch_size, self.num_bs, self.num_ut = 1, 1, len(d2d)
        self.distance_2d = t(d2d, dtype=torch.float64).reshape(1, 1, -1)
        self._distance_2d_out = self.distance_2d
        self.distance_3d = torch.sqrt(self.distance_2d**2 + (h_bs - h_ut) ** 2)
        self.carrier_frequency = t(fc_hz, dtype=torch.float64)
        self.h_bs = t([[h_bs]], dtype=torch.float64)
        self.h_ut = t([[h_ut] * len(d2d)], dtype=torch.float64)
        self.outdoor_los = t([[[los] * len(d2d)]])
        for k, v in extra.items():
            setattr(self, k, t(v, dtype=torch.float64))
        self.torch_rng = torch.Generator().manual_seed(0)
        self.share_by_bs_site = lambda x: x  # one BS: nothing to share
        self.out = {}

    def _update_attr(self, name, value):
        self.out[name] = value


@pytest.fixture(scope="module")
def sionna_tr38901():
    pytest.importorskip("sionna.phy.channel.tr38901", reason="sionna-no-rt (test-only oracle) not installed")
    import torch
    from sionna.phy.channel.tr38901 import rma_scenario, uma_scenario, umi_scenario

    return torch, uma_scenario.UMaScenario, umi_scenario.UMiScenario, rma_scenario.RMaScenario


@pytest.mark.parametrize("fc_ghz", [0.7, 2.0, 3.5, 28.0])
def test_path_loss_equals_sionna(sionna_tr38901, fc_ghz):
    torch, uma, umi, rma = sionna_tr38901
    d2d = list(np.geomspace(10.0, 5000.0, 41))
    cases = [
        (
            uma,
            25.0,
            1.5,
            lambda d, los: (tr38901.uma_los_db if los else tr38901.uma_nlos_db)(d, 25.0, 1.5, fc_ghz),
            {},
        ),
        (
            umi,
            10.0,
            1.5,
            lambda d, los: (tr38901.umi_los_db if los else tr38901.umi_nlos_db)(d, 10.0, 1.5, fc_ghz),
            {},
        ),
        (
            rma,
            35.0,
            1.5,
            lambda d, los: (
                tr38901.rma_los_db(d, 35.0, 1.5, fc_ghz, 5.0)
                if los
                else tr38901.rma_nlos_db(d, 35.0, 1.5, fc_ghz, 5.0, 20.0)
            ),
            {"average_building_height": 5.0, "average_street_width": 20.0},
        ),
    ]
    if fc_ghz > 30.0:
        cases = cases[:2]
    for cls, h_bs, h_ut, ours, extra in cases:
        for los in (True, False):
            stub = _Stub(torch, d2d, h_bs, h_ut, fc_ghz * 1e9, los, **extra)
            if hasattr(cls, "_sample_environment_height"):  # UMa's h_E draw, Sionna's own
                stub._sample_environment_height = types.MethodType(cls._sample_environment_height, stub)
            cls._compute_pathloss_basic(stub)
            theirs = stub.out["_pl_b"].reshape(-1).numpy()
            mine = np.array([ours(d, los) for d in d2d])
            # Sionna's c is 299 792 458 m/s, the table's 3e8: the breakpoint moves by 0.07 %
            np.testing.assert_allclose(mine, theirs, atol=0.02, err_msg=f"{cls.__name__} los={los}")


def test_los_probability_equals_sionna(sionna_tr38901):
    torch, uma, umi, rma = sionna_tr38901
    d2d = list(np.geomspace(5.0, 5000.0, 37))
    for h_ut in (1.5, 14.0, 20.0):
        stub = _Stub(torch, d2d, 25.0, h_ut, 2e9, True)
        theirs = uma.los_probability.fget(stub).reshape(-1).numpy()
        mine = [tr38901.uma_los_probability(d, h_ut) for d in d2d]
        np.testing.assert_allclose(mine, theirs, atol=1e-12)
    stub = _Stub(torch, d2d, 10.0, 1.5, 2e9, True)
    np.testing.assert_allclose(
        [tr38901.umi_los_probability(d, 1.5) for d in d2d],
        umi.los_probability.fget(stub).reshape(-1).numpy(),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        [tr38901.rma_los_probability(d) for d in d2d],
        rma.los_probability.fget(stub).reshape(-1).numpy(),
        atol=1e-12,
    )


# ----------------------------------------------------------------------------- the G2G models
def _uma_cfg(**over):
    base = {
        "channel.g2g_model": "tr38901_uma",
        "tbs.height_m": 25.0,
        "tbs.cell_size_m": 1000.0,
        "tbs.coverage_m": 500.0,
    }
    base.update(over)
    return preset("paper").with_overrides(base)


def test_the_g2g_model_is_the_los_weighted_mean_by_hand():
    cfg = _uma_cfg()
    model = channel_models.g2g_model(cfg)
    record = model.record(cfg)
    d3d = np.array([30.0, 200.0, 900.0, 2500.0])
    got = model.received_power_dbm(record, d3d)
    for d, g in zip(d3d, got):
        d2 = math.sqrt(d * d - 23.5**2)
        p = 1.0 if d2 <= 18 else (18 / d2 + math.exp(-d2 / 63) * (1 - 18 / d2))
        los = tr38901.uma_los_db(d2, 25.0, 1.5, 2.0)
        nlos = tr38901.uma_nlos_db(d2, 25.0, 1.5, 2.0)
        assert g == pytest.approx(10 * math.log10(4000.0) + 30 - (p * los + (1 - p) * nlos), abs=1e-9)


def test_ranges_are_refused_in_one_line_naming_the_field_or_extrapolated_on_request():
    with pytest.raises(ConfigError) as err:
        channel_models.g2g_model(_uma_cfg()).received_power_dbm(
            channel_models.g2g_model(_uma_cfg()).record(_uma_cfg()), np.array([100.0, 7000.0])
        )
    text = str(err.value)
    assert "\n" not in text and "2D distance" in text and "5000" in text and "extrapolate" in text
    bad_height = _uma_cfg(**{"tbs.height_m": 100.0})
    model = channel_models.g2g_model(bad_height)
    with pytest.raises(ConfigError, match=r"tbs\.height_m.*25"):
        model.received_power_dbm(model.record(bad_height), np.array([500.0]))
    bad_fc = _uma_cfg(**{"channel.carrier_frequency_hz": 0.3e9})
    with pytest.raises(ConfigError, match=r"carrier_frequency_hz.*0\.5 to 100"):
        model.received_power_dbm(model.record(bad_fc), np.array([500.0]))
    rma = preset("paper").with_overrides({"channel.g2g_model": "tr38901_rma", "users.height_m": 12.0})
    with pytest.raises(ConfigError, match=r"users\.height_m.*1 to 10"):
        g2g_3gpp.received_power_dbm(g2g_3gpp.record_from_config(rma, g2g_3gpp.RMA), np.array([500.0]))
    ok = _uma_cfg(**{"channel.outside_validity": "extrapolate", "tbs.height_m": 100.0})
    out = model.received_power_dbm(model.record(ok), np.array([500.0, 7000.0]))
    assert np.isfinite(out).all() and out[0] > out[1]


def test_a_ue_at_the_mast_foot_gets_the_10_m_value():
    cfg = _uma_cfg()
    model = channel_models.g2g_model(cfg)
    r = model.record(cfg)
    at_foot = model.received_power_dbm(r, np.array([23.5, math.hypot(5.0, 23.5), math.hypot(10.0, 23.5)]))
    assert at_foot[0] == pytest.approx(at_foot[2], abs=1e-12) and at_foot[1] == pytest.approx(
        at_foot[2], abs=1e-12
    )


def test_a_simulator_runs_on_each_tr38901_model():
    from uavrl.engine.simulator import Simulator

    for name, over in (
        ("tr38901_uma", {"tbs.height_m": 25.0}),
        ("tr38901_umi", {"tbs.height_m": 10.0}),
        ("tr38901_rma", {"tbs.height_m": 35.0}),
    ):
        cfg = _uma_cfg(**{"channel.g2g_model": name, **over})
        sim = Simulator(cfg, 0)
        sim.reset()
        result = sim.step(np.full(sim.n_uavs, 6))
        assert np.isfinite(result.system_reward)


def test_uma_h_e_is_1_m_exactly_up_to_13_m_and_drawn_by_note_1_above():
    # NOTE 1: P(h_E = 1 m) = 1 / (1 + C), C = ((hUT - 13)/10)^1.5 (5/4)(d2D/100)^3 exp(-d2D/150)
    # from 13 m up. By hand at hUT 15 m, d2D 300 m: 0.2^1.5 = 0.089443, 1.25 * 27 = 33.75,
    # e^-2 = 0.135335: C = 0.40853, so h_E = 1 m only with probability 0.7100.
    assert tr38901.uma_environment_c(300.0, 15.0) == pytest.approx(0.40853, abs=1e-5)
    d = np.linspace(10.0, 5000.0, 500)
    for h in (1.5, 5.0, 12.9, tr38901.UMA_H_E_EXACT_MAX_UT_M):
        assert all(tr38901.uma_environment_c(x, h) == 0.0 for x in d), h
    ok = _uma_cfg(**{"users.height_m": 13.0})
    model = channel_models.g2g_model(ok)
    assert np.isfinite(model.received_power_dbm(model.record(ok), np.array([500.0]))).all()
    # the set {12, 15, ..., hUT - 1.5}: 3 values at 20 m (12, 15, 18), 4 at 22.5 m, none below 13.5 m
    assert [tr38901.uma_h_e_choices(h) for h in (13.2, 13.5, 20.0, 22.5)] == [0, 1, 3, 4]
    # d'_BP with h_E = 12 m, hBS 25 m, hUT 20 m, 2 GHz: 4 * 13 * 8 * 2e9 / 3e8 = 2773.33 m
    assert tr38901.breakpoint_he_m(25.0, 20.0, 2.0, 12.0) == pytest.approx(2773.333, abs=1e-3)
    # the mean loss at 20 m, 300 m averages the LoS-weighted loss over h_E, by hand
    h_ut, d2d, fc = 20.0, 300.0, 2.0
    g = 1.25 * 27.0 * math.exp(-2.0)  # (5/4)(d2D/100)^3 exp(-d2D/150)
    c = 0.7**1.5 * g
    p1 = 1.0 / (1.0 + c)
    p_los = (18 / d2d + math.exp(-d2d / 63) * (1 - 18 / d2d)) * (1 + 0.7**1.5 * g)
    dd = d3(d2d, 25.0, h_ut)

    def mean_at(h_e):
        dbp = 4 * (25.0 - h_e) * (h_ut - h_e) * fc * 1e9 / 3e8
        if d2d <= dbp:
            los = 28 + 22 * LG(dd) + 20 * LG(fc)
        else:
            los = 28 + 40 * LG(dd) + 20 * LG(fc) - 9 * LG(dbp**2 + (25.0 - h_ut) ** 2)
        nlos = max(los, 13.54 + 39.08 * LG(dd) + 20 * LG(fc) - 0.6 * (h_ut - 1.5))
        return p_los * los + (1 - p_los) * nlos

    want = p1 * mean_at(1.0) + (1 - p1) / 3 * (mean_at(12.0) + mean_at(15.0) + mean_at(18.0))
    # h_E moves the breakpoint: at 1 km, h_E = 18 m puts a 20 m UE past d'_BP = 373 m (PL2), 1 m does not
    lo1, lo18 = (
        tr38901.uma_los_he_db(1000.0, 25.0, 20.0, 2.0, 1.0),
        tr38901.uma_los_he_db(1000.0, 25.0, 20.0, 2.0, 18.0),
    )
    d_k = d3(1000.0, 25.0, 20.0)
    assert lo1 == pytest.approx(28 + 22 * LG(d_k) + 20 * LG(2.0), abs=1e-9)
    pl2 = 28 + 40 * LG(d_k) + 20 * LG(2.0) - 9 * LG((4 * 7 * 2 * 2e9 / 3e8) ** 2 + 25.0)
    assert lo18 == pytest.approx(pl2, abs=1e-9) and lo18 - lo1 > 5.0
    assert tr38901.uma_mean_over_h_e_db(d2d, 25.0, h_ut, fc) == pytest.approx(want, abs=1e-9)
    uma = g2g_3gpp.UMA
    assert g2g_3gpp.mean_path_loss_db(uma, d2d, 25.0, h_ut, fc, 5.0, 20.0) == pytest.approx(want, abs=1e-9)
    high = _uma_cfg(**{"users.height_m": 15.0})  # no longer refused: NOTE 1's draw, averaged
    assert np.isfinite(model.received_power_dbm(model.record(high), np.array([500.0]))).all()
    with pytest.raises(ConfigError, match="users.height_m"):  # Table 7.4.1-1 stops at 22.5 m
        model.received_power_dbm(model.record(_uma_cfg(**{"users.height_m": 25.0})), np.array([500.0]))
    # UMi keeps the table's 1.5-22.5 m (its h_E is 1 m with no draw)
    umi = preset("paper").with_overrides({"channel.g2g_model": "tr38901_umi", "tbs.height_m": 10.0})
    rec = g2g_3gpp.record_from_config(umi, g2g_3gpp.UMI)._replace(h_ut_m=15.0)
    g2g_3gpp.check_ranges(rec, np.array([100.0]), "umi")


def test_the_layouts_h_e_is_drawn_per_link_by_note_1():
    from uavrl.world.scenario import make_scenario

    cfg = preset("urban-3gpp").with_overrides({"users.height_m": 20.0, "channel.g2g_fading": "drawn"})
    sc = make_scenario(cfg, 1)
    rec = channel_models.g2g_model(cfg).record(cfg)
    d2d = g2g_3gpp.d2d_m(rec, sc.tbs_distance_m())
    h_e = g2g_3gpp.layout_h_e_m(rec, sc, d2d)
    assert set(np.unique(h_e)) <= {1.0, 12.0, 15.0, 18.0}
    p1 = 1.0 / (1.0 + np.vectorize(tr38901.uma_environment_c)(np.maximum(d2d, 10.0), 20.0))
    assert (h_e == 1.0).mean() == pytest.approx(p1.mean(), abs=0.04)  # 1600 links: sampling error ~0.01
    others = h_e[h_e > 1.0]
    for v in (12.0, 15.0, 18.0):  # uniform over the set
        assert (others == v).mean() == pytest.approx(1 / 3, abs=0.1)
    np.testing.assert_array_equal(h_e, g2g_3gpp.layout_h_e_m(rec, sc, d2d))  # the layout's, reproducible
    # a link with h_E = 12 m has the drawn loss of that h_E (the LoS state and fields as before)
    loss = g2g_3gpp.layout_path_loss_db(rec, sc)
    j, m = np.argwhere(h_e == 12.0)[0]
    d = max(d2d[j, m], 10.0)
    candidates = [
        tr38901.uma_los_he_db(d, 25.0, 20.0, 2.0, 12.0),
        tr38901.uma_nlos_he_db(d, 25.0, 20.0, 2.0, 12.0),
    ]
    assert any(abs(loss[j, m] - c) < 6.0 * 6 for c in candidates)  # within 6 sigma of its state's mean
    assert np.isfinite(loss).all()
    low = preset("urban-3gpp").with_overrides({"channel.g2g_fading": "drawn"})  # 1.5 m: all 1 m, no draw
    rec_low = channel_models.g2g_model(low).record(low)
    assert (g2g_3gpp.layout_h_e_m(rec_low, make_scenario(low, 1), d2d) == 1.0).all()
