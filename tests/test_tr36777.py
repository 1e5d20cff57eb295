"""TR 36.777 Annex B (UMa-AV, UMi-AV, RMa-AV): LoS probability, path loss and shadow-fading std by
height band, against numbers computed here by hand from Tables B-1..B-3, and against the formula
text of the tables as the ``tr3gpp`` package holds it (a hand-verified data package, test-only;
skipped where it is not installed), evaluated by a small LaTeX reader below. Includes the
regression tests of the two errors known in public ports."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from uavrl.radio import tr36777, tr38901
from uavrl.radio.tr36777 import RMA, UMA, UMI

LG = math.log10
FS = 20 * LG(40 * math.pi / 3)  # 20 log10(40 pi / 3) = 32.44 dB: free space at 1 GHz, 1 m


def d3(d2d, h_bs, h_ut):
    return math.hypot(d2d, h_bs - h_ut)


# ----------------------------------------------------------------------------- by hand
def test_the_free_space_constant_is_32_44_db():
    assert abs(FS - 32.44) < 0.005
    assert tr36777.free_space_db(1.0, 1.0) == pytest.approx(FS, abs=1e-12)


def test_los_probability_by_band_by_hand():
    # UMa-AV at 50 m: d1 = max(460 log10 50 - 700, 18) = 81.5 m, p1 = 4300 log10 50 - 3800 = 3505.6 m
    h = 50.0
    d1, p1 = max(460 * LG(h) - 700, 18), 4300 * LG(h) - 3800
    assert d1 == pytest.approx(81.53, abs=0.01) and p1 == pytest.approx(3505.6, abs=0.1)
    assert tr36777.los_probability(UMA, 50.0, h) == 1.0
    d = 1000.0
    assert tr36777.los_probability(UMA, d, h) == pytest.approx(
        d1 / d + math.exp(-d / p1) * (1 - d1 / d), abs=1e-12
    )
    assert tr36777.los_probability(UMA, 4000.0, 150.0) == 1.0  # above 100 m: always LoS
    # UMi-AV at 100 m: d1 = max(294.05 * 2 - 432.94, 18) = 155.16, p1 = 233.98 * 2 - 0.95 = 467.01
    d1, p1 = 294.05 * 2 - 432.94, 233.98 * 2 - 0.95
    assert tr36777.los_probability(UMI, 600.0, 100.0) == pytest.approx(
        d1 / 600 + math.exp(-600 / p1) * (1 - d1 / 600), abs=1e-12
    )
    # RMa-AV at 20 m: d1 = max(1350.8 log10 20 - 1602, 18) = 155.4,
    # p1 = max(15021 log10 20 - 16053, 1000) = 3489
    d1 = 1350.8 * LG(20) - 1602
    assert d1 == pytest.approx(155.43, abs=0.01)
    p1 = max(15021 * LG(20) - 16053, 1000)
    assert tr36777.los_probability(RMA, 3000.0, 20.0) == pytest.approx(
        d1 / 3000 + math.exp(-3000 / p1) * (1 - d1 / 3000), abs=1e-12
    )
    assert tr36777.los_probability(RMA, 9000.0, 41.0) == 1.0
    # the terrestrial bands are TR 38.901's
    assert tr36777.los_probability(UMA, 300.0, 20.0) == tr38901.uma_los_probability(300.0, 20.0)
    assert tr36777.los_probability(UMI, 300.0, 5.0) == tr38901.umi_los_probability(300.0, 5.0)
    assert tr36777.los_probability(RMA, 300.0, 5.0) == tr38901.rma_los_probability(300.0)


def test_uma_av_path_loss_by_hand():
    h, d2d, fc = 100.0, 1500.0, 2.0
    d = d3(d2d, 25.0, h)
    assert tr36777.path_loss_los_db(UMA, d2d, 25.0, h, fc) == pytest.approx(
        28 + 22 * LG(d) + 20 * LG(fc), abs=1e-9
    )
    nlos = -17.5 + (46 - 7 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    assert tr36777.path_loss_nlos_db(UMA, d2d, 25.0, h, fc) == pytest.approx(nlos, abs=1e-9)


def test_umi_av_path_loss_by_hand():
    h, d2d, fc = 60.0, 800.0, 2.0
    d = d3(d2d, 10.0, h)
    los = max(20 * LG(40 * math.pi * d * fc / 3), 30.9 + (22.25 - 0.5 * LG(h)) * LG(d) + 20 * LG(fc))
    assert tr36777.path_loss_los_db(UMI, d2d, 10.0, h, fc) == pytest.approx(los, abs=1e-9)
    nlos = max(los, 32.4 + (43.2 - 7.6 * LG(h)) * LG(d) + 20 * LG(fc))
    assert tr36777.path_loss_nlos_db(UMI, d2d, 10.0, h, fc) == pytest.approx(nlos, abs=1e-9)


def test_rma_av_path_loss_by_hand():
    h, d2d, fc = 120.0, 5000.0, 0.7
    d = d3(d2d, 35.0, h)
    los = max(23.9 - 1.8 * LG(h), 20) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    assert tr36777.path_loss_los_db(RMA, d2d, 35.0, h, fc) == pytest.approx(los, abs=1e-9)
    nlos = max(los, -12 + (35 - 5.3 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3))
    assert tr36777.path_loss_nlos_db(RMA, d2d, 35.0, h, fc) == pytest.approx(nlos, abs=1e-9)


def test_shadow_fading_std_by_band_by_hand():
    assert tr36777.sigma_los_db(UMA, 500.0, 25.0, 100.0, 2.0) == pytest.approx(
        4.64 * math.exp(-0.66), abs=1e-12
    )
    assert tr36777.sigma_los_db(UMI, 500.0, 10.0, 50.0, 2.0) == pytest.approx(5 * math.exp(-0.5), abs=1e-12)
    assert tr36777.sigma_los_db(UMI, 500.0, 10.0, 250.0, 2.0) == 2.0  # 5 e^-2.5 = 0.41: floored at 2
    assert tr36777.sigma_los_db(RMA, 500.0, 35.0, 100.0, 2.0) == pytest.approx(
        4.2 * math.exp(-0.46), abs=1e-12
    )
    assert [tr36777.sigma_nlos_db(s, 50.0) for s in (UMA, UMI)] == [6.0, 8.0]
    assert tr36777.sigma_nlos_db(RMA, 30.0) == 6.0
    assert [tr36777.sigma_nlos_db(s, 1.5) for s in (UMA, UMI, RMA)] == [6.0, 7.82, 8.0]
    assert tr36777.sigma_los_db(UMA, 500.0, 25.0, 1.5, 2.0) == 4.0


# ----------------------------------------------------------------------------- the public-port bugs
def test_rma_av_nlos_uses_40_pi_not_4_pi():
    # 30 m UAV, 2 km: the NLoS term binds. With 40 pi (the standard) it is 116.1 dB; written
    # 4 pi it is 20 dB lower, under the LoS loss, and the max() returns the LoS 108.6 dB instead.
    h, d2d, fc = 30.0, 2000.0, 2.0
    d = d3(d2d, 35.0, h)
    los = max(23.9 - 1.8 * LG(h), 20) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    true_nlos = -12 + (35 - 5.3 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    buggy_nlos = -12 + (35 - 5.3 * LG(h)) * LG(d) + 20 * LG(4 * math.pi * fc / 3)
    assert true_nlos == pytest.approx(116.1, abs=0.1) and los == pytest.approx(108.6, abs=0.1)
    assert true_nlos - buggy_nlos == pytest.approx(20.0, abs=1e-9)
    got = tr36777.path_loss_nlos_db(RMA, d2d, 35.0, h, fc)
    assert got == pytest.approx(true_nlos, abs=1e-9)
    assert abs(got - max(los, buggy_nlos)) > 7.0


def test_umi_av_nlos_keeps_its_log_distance_factor_and_the_carrier_in_ghz():
    h, d2d, fc_ghz = 100.0, 500.0, 2.0
    d = d3(d2d, 10.0, h)
    los = tr36777.path_loss_los_db(UMI, d2d, 10.0, h, fc_ghz)
    true = max(los, 32.4 + (43.2 - 7.6 * LG(h)) * LG(d) + 20 * LG(fc_ghz))
    dropped_factor = max(los, 32.4 + (43.2 - 7.6 * LG(h)) + 20 * LG(fc_ghz))
    carrier_in_hz = max(los, 32.4 + (43.2 - 7.6 * LG(h)) * LG(d) + 20 * LG(fc_ghz * 1e9))
    got = tr36777.path_loss_nlos_db(UMI, d2d, 10.0, h, fc_ghz)
    assert got == pytest.approx(true, abs=1e-9)
    assert got > los + 10.0  # the NLoS term binds here, so both errors show
    assert abs(got - dropped_factor) > 10.0 and abs(got - carrier_in_hz) > 100.0


def test_the_compiled_functions_equal_their_python_source():
    rng = np.random.default_rng(7)
    for _ in range(40):
        s = int(rng.integers(0, 3))
        h = float(rng.uniform(1.5, 300.0))
        d = float(rng.uniform(10.0, 4000.0))
        for fn, args in (
            (tr36777.path_loss_nlos_db, (s, d, 25.0, h, 2.0)),
            (tr36777.los_probability, (s, d, h)),
            (tr36777.mean_path_loss_db, (s, d, 25.0, h, 2.0)),
            (tr36777.sigma_los_db, (s, d, 25.0, h, 2.0)),
        ):
            assert fn(*args) == pytest.approx(fn.py_func(*args), rel=1e-13)


def test_ranges_are_refused_in_one_line_or_extrapolated():
    from uavrl.core.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        tr36777.check_av_range(
            UMA, 25.0, np.array([100.0, 200.0]), np.array([50.0, 5000.0]), 2.0, extrapolate=False
        )
    assert "\n" not in str(err.value) and "4000" in str(err.value) and "extrapolate" in str(err.value)
    with pytest.raises(ConfigError, match="height"):
        tr36777.check_av_range(UMI, 10.0, np.array([350.0]), np.array([100.0]), 2.0, extrapolate=False)
    with pytest.raises(ConfigError, match="carrier"):
        tr36777.check_av_range(RMA, 35.0, np.array([50.0]), np.array([100.0]), 0.2, extrapolate=False)
    tr36777.check_av_range(UMA, 25.0, np.array([350.0]), np.array([9000.0]), 2.0, extrapolate=True)
    tr36777.check_av_range(RMA, 35.0, np.array([300.0]), np.array([9999.0]), 2.0, extrapolate=False)


# ----------------------------------------------------------------------------- tr3gpp's tables as the oracle
_VARS = {"h_{UT}": "hUT", "d_{3D}": "d3D", "d_{2D}": "d2D", "f_c": "fc"}


def latex_to_python(tex: str) -> str:
    """The subset of LaTeX the Annex B formulas use, as a Python expression."""
    s = tex.split("=", 1)[1] if re.match(r"\s*(PL|\\sigma)", tex) else tex
    for a, b in (("\\left(", "("), ("\\right)", ")"), ("\\;", " "), ("\\{", "("), ("\\}", ")")):
        s = s.replace(a, b)
    s = re.sub(r"PL_\{[A-Za-z-]+-LOS\}", " PLLOS ", s)
    s = s.replace("PL'", " PLFS ")
    for a, b in _VARS.items():
        s = s.replace(a, f" {b} ")
    s = (
        s.replace("\\log_{10}", " LOG ")
        .replace("\\exp", " EXP ")
        .replace("\\max", " MAX ")
        .replace("\\pi", " PI ")
    )
    while "\\dfrac" in s:
        s = re.sub(r"\\dfrac\{([^{}]*)\}\{([^{}]*)\}", r"((\1)/(\2))", s)
    tokens = re.findall(r"\d+\.?\d*|[A-Za-z0-9]+|[()+\-*/,]", s)
    out: list[str] = []
    value_end = re.compile(r"^(\d.*|[A-Za-z]+\w*|\))$")
    value_start = re.compile(r"^(\d.*|[A-Za-z]+\w*|\()$")
    for tok in tokens:
        if (
            out
            and value_end.match(out[-1])
            and value_start.match(tok)
            and out[-1] not in ("LOG", "EXP", "MAX")
        ):
            out.append("*")
        out.append(tok)
    return " ".join(out).replace("LOG", "math.log10").replace("EXP", "math.exp").replace("MAX", "max")


def _evaluate(tex: str, **env: float) -> float:
    return float(eval(latex_to_python(tex), {"math": math, "PI": math.pi, "max": max}, dict(env)))  # noqa: S307


@pytest.fixture(scope="module")
def annex_b():
    tr3gpp = pytest.importorskip("tr3gpp", reason="tr3gpp (test-only oracle) not installed")
    return tr3gpp.tr36777.annex("B")


def _aerial_row(rows, height_m):
    for r in rows:
        if "According" not in r.pathloss and (height_m > 22.5 or "10m <" in r.height_range):
            return r.pathloss
    raise AssertionError("no aerial row")


SCEN = {UMA: ("UMa-AV", 25.0), UMI: ("UMi-AV", 10.0), RMA: ("RMa-AV", 35.0)}


@pytest.mark.parametrize("scenario", [UMA, UMI, RMA])
def test_path_loss_equals_the_tables_formula_text(annex_b, scenario):
    name, h_bs = SCEN[scenario]
    los_tex = _aerial_row(annex_b.pathloss(scenario=name, condition="LOS"), 50.0)
    nlos_tex = _aerial_row(annex_b.pathloss(scenario=name, condition="NLOS"), 50.0)
    for h in (25.0, 40.0, 80.0, 100.0):
        for d2d in (30.0, 300.0, 1200.0, 3900.0):
            for fc in (0.7, 2.0, 3.5):
                d = d3(d2d, h_bs, h)
                env = {"hUT": h, "d3D": d, "fc": fc, "PLFS": 20 * LG(40 * math.pi * d * fc / 3)}
                los = _evaluate(los_tex, **env)
                assert tr36777.path_loss_los_db(scenario, d2d, h_bs, h, fc) == pytest.approx(los, abs=1e-9)
                nlos = _evaluate(nlos_tex, PLLOS=los, **env)
                assert tr36777.path_loss_nlos_db(scenario, d2d, h_bs, h, fc) == pytest.approx(nlos, abs=1e-9)


@pytest.mark.parametrize("scenario", [UMA, UMI, RMA])
def test_los_probability_equals_the_tables_formula_text(annex_b, scenario):
    name, _ = SCEN[scenario]
    row = next(r for r in annex_b.los_probability(scenario=name) if "p_1" in r.los_probability)
    parts = dict(
        re.match(r"\s*([pd])_1\s*=\s*(.*)", p).groups()
        for p in row.los_probability.split("\\quad")[1:]
        if re.match(r"\s*[pd]_1", p)
    )
    for h in (25.0, 30.0, 39.0):
        p1 = _evaluate(parts["p"].strip(" ;"), hUT=h)
        d1 = _evaluate(parts["d"].strip(" ;"), hUT=h)
        for d2d in (10.0, 100.0, 800.0, 3000.0):
            expect = 1.0 if d2d <= d1 else d1 / d2d + math.exp(-d2d / p1) * (1 - d1 / d2d)
            assert tr36777.los_probability(scenario, d2d, h) == pytest.approx(expect, abs=1e-12)


@pytest.mark.parametrize("scenario", [UMA, UMI, RMA])
def test_shadow_fading_std_equals_the_tables_formula_text(annex_b, scenario):
    name, h_bs = SCEN[scenario]
    los = next(
        r for r in annex_b.shadow_fading_std(scenario=name, condition="LOS") if "According" not in r.sf_std
    )
    nlos = next(
        r for r in annex_b.shadow_fading_std(scenario=name, condition="NLOS") if "According" not in r.sf_std
    )
    for h in (25.0, 35.0, 90.0, 250.0):
        assert tr36777.sigma_los_db(scenario, 500.0, h_bs, h, 2.0) == pytest.approx(
            _evaluate(los.sf_std, hUT=h)
        )
    assert tr36777.sigma_nlos_db(scenario, 30.0) == pytest.approx(_evaluate(nlos.sf_std, hUT=30.0))


def test_uma_av_below_the_aerial_band_keeps_38901s_h_e_rule():
    # UMa-AV sends hUT <= 22.5 m to TR 38.901 UMa, whose h_E = 1 m is exact only up to 13 m
    from uavrl.core.errors import ConfigError

    for ok in (1.5, 13.0, 22.6, 150.0):
        tr36777.check_av_range(UMA, 25.0, np.array([ok]), np.array([100.0]), 2.0, extrapolate=False)
    with pytest.raises(ConfigError) as err:
        tr36777.check_av_range(UMA, 25.0, np.array([50.0, 18.0]), np.array([100.0]), 2.0, extrapolate=False)
    text = str(err.value)
    assert "\n" not in text and "UMa-AV" in text and "18" in text and "NOTE 1" in text
    tr36777.check_av_range(UMA, 25.0, np.array([18.0]), np.array([100.0]), 2.0, extrapolate=True)
    tr36777.check_av_range(UMI, 10.0, np.array([18.0]), np.array([100.0]), 2.0, extrapolate=False)
