"""The TBS-to-UAV backhaul by TR 36.777 (the report of ``uavrl scenario --backhaul``): the SNR of
the best working TBS by hand from Tables B-1 and B-2, crashed TBSs ignored, ranges refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.radio.backhaul import backhaul_snr_db

LG = math.log10


def test_rma_av_backhaul_snr_by_hand():
    cfg = preset("realistic-power").with_overrides({"tbs.height_m": 35.0})
    tbs = np.array([[0.0, 0.0], [3000.0, 0.0], [0.0, 500.0]])
    working = np.array([True, True, False])  # the nearest TBS (500 m) is crashed
    uav = np.array([[1000.0, 0.0, 30.0]])
    snr, arg = backhaul_snr_db(cfg, "rma-av", tbs, working, uav)
    # RMa-AV at 30 m, 1 km from TBS 0 (Table B-1): d1 = max(1350.8 log10 30 - 1602, 18),
    # p1 = max(15021 log10 30 - 16053, 1000)
    h, d2d, fc = 30.0, 1000.0, 2.0
    d1, p1 = max(1350.8 * LG(h) - 1602, 18), max(15021 * LG(h) - 16053, 1000)
    p = d1 / d2d + math.exp(-d2d / p1) * (1 - d1 / d2d)
    d = math.hypot(d2d, 35.0 - h)
    los = max(23.9 - 1.8 * LG(h), 20) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    nlos = max(los, -12 + (35 - 5.3 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3))
    loss = p * los + (1 - p) * nlos
    noise = -174 + 10 * LG(180e3)
    assert arg.tolist() == [0]
    assert snr[0] == pytest.approx(46.0 - loss - noise, abs=1e-9)


def test_no_working_tbs_means_no_backhaul_and_ranges_are_refused():
    cfg = preset("realistic-power").with_overrides({"tbs.height_m": 35.0})
    snr, arg = backhaul_snr_db(cfg, "rma-av", [[0.0, 0.0]], [False], [[100.0, 0.0, 50.0]])
    assert arg.tolist() == [-1] and snr[0] == -np.inf
    with pytest.raises(ConfigError, match="UAV height"):
        backhaul_snr_db(cfg, "rma-av", [[0.0, 0.0]], [True], [[100.0, 0.0, 400.0]])
    with pytest.raises(ConfigError, match="--backhaul"):
        backhaul_snr_db(cfg, "sma-av", [[0.0, 0.0]], [True], [[100.0, 0.0, 50.0]])


def test_the_scenario_command_prints_the_backhaul_or_one_line(capsys):
    from uavrl.experiments.cli import main

    assert main(["scenario", "--backhaul", "rma-av", "-o", "uav.altitude_max_m=300"]) == 0
    out = capsys.readouterr().out
    assert "backhaul by TR 36.777 RMA-AV" in out and out.count(" dB (") == 16  # 8 UAVs x 2 altitudes
    assert main(["scenario", "--backhaul", "rma-av"]) == 2  # the paper flies to 500 m
    captured = capsys.readouterr()
    assert "backhaul by" not in captured.out and captured.err.count("\n") == 1 and "300" in captured.err


def _phi(x):
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def test_uma_av_backhaul_outage_with_table_b3s_height_dependent_sigma_by_hand():
    from uavrl.radio.backhaul import backhaul_outage

    cfg = preset("realistic-power").with_overrides({"tbs.height_m": 25.0})
    tbs, working = np.array([[0.0, 0.0]]), np.array([True])
    h, d2d, fc = 50.0, 1000.0, 2.0
    uav = np.array([[d2d, 0.0, h]])
    # Table B-1, UMa-AV 22.5-100 m: d1 = max(460 log10 50 - 700, 18) = 81.53, p1 = 4300 log10 50 -
    # 3800 = 3505.6; Pr_LOS = d1/d + exp(-d/p1)(1 - d1/d) = 0.7721
    d1, p1 = max(460 * LG(h) - 700, 18), 4300 * LG(h) - 3800
    p = d1 / d2d + math.exp(-d2d / p1) * (1 - d1 / d2d)
    assert p == pytest.approx(0.7721, abs=1e-4)
    # Table B-2: LoS 28 + 22 log10 d3D + 20 log10 fc; NLoS -17.5 + (46 - 7 log10 h) log10 d3D +
    # 20 log10(40 pi fc / 3). Table B-3: sigma_LoS = 4.64 exp(-0.0066 h) = 3.336 dB, sigma_NLoS 6 dB.
    d = math.hypot(d2d, 25.0 - h)
    los = 28 + 22 * LG(d) + 20 * LG(fc)
    nlos = -17.5 + (46 - 7 * LG(h)) * LG(d) + 20 * LG(40 * math.pi * fc / 3)
    s_los = 4.64 * math.exp(-0.0066 * h)
    assert s_los == pytest.approx(3.336, abs=1e-3)
    budget = 46.0 - (-174 + 10 * LG(180e3))
    for thr in (40.0, 60.0, 68.0):
        want = p * _phi((thr - (budget - los)) / s_los) + (1 - p) * _phi((thr - (budget - nlos)) / 6.0)
        got = backhaul_outage(cfg, "uma-av", tbs, working, uav, thr)
        assert got[0] == pytest.approx(want, abs=1e-12), thr
    # monotone in the threshold, 1 with no working TBS
    q = [backhaul_outage(cfg, "uma-av", tbs, working, uav, t)[0] for t in (0.0, 50.0, 70.0, 120.0)]
    assert q == sorted(q) and q[0] < 1e-6 and q[-1] > 1 - 1e-6
    assert backhaul_outage(cfg, "uma-av", tbs, [False], uav, 0.0).tolist() == [1.0]
    # above 100 m UMa-AV is LoS for sure: the LoS term alone, with the smaller sigma of 150 m
    high = np.array([[d2d, 0.0, 150.0]])
    d = math.hypot(d2d, 125.0)
    s150 = 4.64 * math.exp(-0.0066 * 150.0)
    want = _phi((60.0 - (budget - (28 + 22 * LG(d) + 20 * LG(fc)))) / s150)
    assert backhaul_outage(cfg, "uma-av", tbs, working, high, 60.0)[0] == pytest.approx(want, abs=1e-12)


def test_the_scenario_command_prints_the_outage_at_the_threshold(capsys):
    from uavrl.experiments.cli import main

    argv = ["scenario", "--backhaul", "rma-av", "-o", "uav.altitude_max_m=300", "--backhaul-snr-db"]
    assert main([*argv, "55"]) == 0
    out = capsys.readouterr().out
    assert "P(SNR < 55 dB)" in out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith("U") and "dB" in line]
    probs = [float(r[6]) for r in rows] + [float(r[10]) for r in rows]
    assert len(probs) == 16 and all(0.0 <= q <= 1.0 for q in probs)
    assert main([*argv, "nan"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--backhaul-snr-db" in err
