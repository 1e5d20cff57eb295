"""The P.1410 city: line of sight by geometry against hand-placed buildings and a brute-force
march along each segment, and the empirical LoS probability against elevation beside
Al-Hourani's sigmoid for his four environments (the statistical test, with its tolerances)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavrl.radio import city

EDGES = np.arange(5.0, 95.0, 5.0)


def _one_building(h=20.0):
    # one 10 m square at [0, 10] x [0, 10], the grid's period 20 m
    return city.City(0.0, 0.0, 20.0, 10.0, np.array([[h]]))


def test_a_segment_is_blocked_exactly_when_it_enters_the_footprint_below_the_roof():
    c = _one_building(20.0)
    # from (-5, 5, 1.5) east: the footprint begins 5 m on; the segment's height there is
    # 1.5 + (z1 - 1.5) * 5 / 105; it equals the roof's 20 m at z1 = 1.5 + 18.5 * 21 = 390 m
    ground = np.array([[-5.0, 5.0, 1.5], [-5.0, 5.0, 1.5]])
    air = np.array([[100.0, 5.0, 389.0], [100.0, 5.0, 391.0]])
    assert city.line_of_sight(c, ground, air).tolist() == [False, True]
    # passing beside the footprint (y = 12) is never blocked, nor going away from it
    assert city.line_of_sight(c, [[-5.0, 12.0, 1.5]], [[100.0, 12.0, 2.0]]).tolist() == [True]
    assert city.line_of_sight(c, [[-5.0, 5.0, 1.5]], [[-100.0, 5.0, 2.0]]).tolist() == [True]


def test_line_of_sight_equals_a_brute_force_march():
    rng = np.random.default_rng(0)
    c = city.make_city(0.3, 500.0, 15.0, 600.0, 4)
    ground, air, _ = city.sample_links(c, 300, rng, altitude_m=(30.0, 120.0), region_m=200.0)
    exact = city.line_of_sight(c, ground, air)
    t = np.linspace(0.0, 1.0, 10001)[None, :, None]
    pts = ground[:, None, :] + t * (air - ground)[:, None, :]  # (K, 10001, 3), at most 14 cm apart
    i = np.floor((pts[..., 0] - c.x0_m) / c.period_m).astype(int)
    j = np.floor((pts[..., 1] - c.y0_m) / c.period_m).astype(int)
    n = c.heights_m.shape[0]
    inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
    u = pts[..., 0] - c.x0_m - i * c.period_m
    v = pts[..., 1] - c.y0_m - j * c.period_m
    roof = np.where(inside, c.heights_m[np.clip(i, 0, n - 1), np.clip(j, 0, n - 1)], -1.0)
    hit = inside & (u <= c.width_m) & (v <= c.width_m) & (pts[..., 2] < roof)
    brute = ~hit.any(axis=1)
    # the march can only miss a clip thinner than its step, so it never blocks what the exact test clears
    assert not np.any(exact & ~brute)
    assert np.mean(exact != brute) < 0.01
    assert 0.1 < exact.mean() < 0.9  # both outcomes occur


def test_the_city_has_the_p1410_parameters():
    c = city.make_city(0.3, 500.0, 15.0, 20000.0, 1)
    assert c.width_m == pytest.approx(1000 * math.sqrt(0.3 / 500))
    assert c.period_m == pytest.approx(1000 / math.sqrt(500))
    assert (c.width_m / c.period_m) ** 2 == pytest.approx(0.3)  # the built-up fraction alpha
    # Rayleigh(gamma): mean gamma sqrt(pi / 2), P(h > gamma) = e^-1/2
    assert c.heights_m.mean() == pytest.approx(15 * math.sqrt(math.pi / 2), rel=0.01)
    assert (c.heights_m > 15).mean() == pytest.approx(math.exp(-0.5), abs=0.01)


@pytest.fixture(scope="module")
def curves():
    # 20 000 links per environment: about 1100 per 5-degree bin, a binomial error <= 0.015
    return {name: city.empirical_los_curve(env, 20000, 1, EDGES) for name, env in city.ENVIRONMENTS.items()}


def test_highrise_urban_reproduces_al_hourani_within_rms_007(curves):
    env = city.ENVIRONMENTS["highrise-urban"]
    c, f, n = curves["highrise-urban"]
    assert city.rms(f, city.al_hourani_los(c, env.a, env.b)) < 0.07


@pytest.mark.parametrize("name", ["suburban", "urban", "dense-urban"])
def test_the_other_cities_are_more_obstructed_than_the_sigmoid(curves, name):
    # A street-level UE beside P.1410's buildings is blocked more often at 15-60 degrees than
    # Al-Hourani's sigmoid says (docs/fidelity.md): the city never has more LoS than the sigmoid
    # (beyond the sampling error) and has at least 0.1 less somewhere.
    env = city.ENVIRONMENTS[name]
    c, f, n = curves[name]
    ref = city.al_hourani_los(c, env.a, env.b)
    assert np.all(f <= ref + 0.05)
    assert np.max(ref - f) > 0.1


def test_each_city_curve_is_a_sigmoid_of_its_own_and_the_environments_are_ordered(curves):
    for name, (c, f, n) in curves.items():
        a, b = city.fit_sigmoid(c, f, n)
        assert city.rms(f, city.al_hourani_los(c, a, b)) < 0.06, name
        assert f[-1] > 0.85 and f[0] < 0.5, name  # LoS overhead, mostly not at 5-10 degrees
    order = ["suburban", "urban", "dense-urban", "highrise-urban"]
    mid = slice(2, 12)  # 15-65 degrees
    for lo, hi in zip(order, order[1:]):
        assert np.all(curves[lo][1][mid] >= curves[hi][1][mid] - 0.03), (lo, hi)


def test_the_command_prints_the_table_and_writes_the_figure(tmp_path, capsys):
    from uavrl.experiments.cli import main

    out = tmp_path / "fig" / "city-los.png"
    assert main(["city-los", "--links", "2000", "--figure", str(out)]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in city.ENVIRONMENTS) and out.stat().st_size > 10_000
    assert main(["city-los", "--links", "5"]) == 2
    assert "--links" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(city.ENVIRONMENTS))
def test_the_city_presets_hold_the_sigmoid_of_their_city(curves, name):
    # the presets' (a, b) were fitted to 100 000 links; the 20 000 of seed 1 follow them within 0.05
    from uavrl.core.config import preset

    env, cfg = city.ENVIRONMENTS[name], preset(f"city-{name}")
    c, f, n = curves[name]
    assert city.rms(f, city.al_hourani_los(c, cfg.channel.los_a, cfg.channel.los_b)) < 0.05
    same = preset(name).channel  # Al-Hourani's excess losses are kept
    assert (cfg.channel.eta_los_db, cfg.channel.eta_nlos_db) == (same.eta_los_db, same.eta_nlos_db)
    assert env.name == name


def test_the_p1410_closed_form_by_hand():
    # urban (0.3, 500 /km^2, 15 m), h_tx 100 m, h_rx 1.5 m, r = 300 m: m = floor(0.3 sqrt(150)) =
    # floor(3.674) = 3; the crossing heights 100 - (n + 1/2) 98.5 / 3 = 83.583, 50.75, 17.917 m;
    # 1 - exp(-z^2 / 450) = 1.0000, 0.996732, 0.509980; the product 0.50833.
    theta = math.degrees(math.atan(98.5 / 300.0))
    p = city.p1410_los_probability(theta, 100.0, 0.3, 500.0, 15.0)
    assert float(p) == pytest.approx(0.50833, abs=1e-5)
    # r sqrt(alpha beta) < 1: no building crossed (m = 0), LoS for sure; overhead likewise
    theta_near = math.degrees(math.atan(98.5 / 80.0))  # r = 80 m, 0.08 * 12.25 < 1
    assert np.all(city.p1410_los_probability([theta_near, 90.0], 100.0, 0.3, 500.0, 15.0) == 1.0)


def test_the_closed_form_fits_the_sigmoid_for_suburban_and_urban_only():
    # Over the same links (UAV at 100-500 m), P.1410's closed form is within RMS 0.06 of
    # Al-Hourani's sigmoid for suburban and urban, and more than 0.1 away for dense and
    # high-rise urban: its LoS overhead is 1, where the high-rise sigmoid says
    # 1 / (1 + 27.23 exp(-0.08 (90 - 27.23))) = 0.848 (by hand: exp(-5.0216) = 0.006594).
    gaps = {}
    for name, env in city.ENVIRONMENTS.items():
        cf = city.p1410_los_curve(env, 20000, 0, EDGES)
        gaps[name] = city.rms(cf, city.al_hourani_los(0.5 * (EDGES[:-1] + EDGES[1:]), env.a, env.b))
    assert gaps["suburban"] < 0.06 and gaps["urban"] < 0.06, gaps
    assert gaps["dense-urban"] > 0.1 and gaps["highrise-urban"] > 0.1, gaps
    env = city.ENVIRONMENTS["highrise-urban"]
    assert float(city.al_hourani_los(90.0, env.a, env.b)) == pytest.approx(0.848, abs=1e-3)


@pytest.mark.parametrize("theta", [30.0, 45.0, 60.0])
def test_no_city_that_differs_only_in_gamma_holds_both_dense_and_highrise_sigmoids(theta):
    # Dense and high-rise urban share (alpha, beta); heights scale with gamma, so a ray at
    # elevation theta over the dense city meets the buildings as one at atan(tan(theta) 50 / 20)
    # over the high-rise city does (up to the 1.5 m UE height). The geometry keeps that
    # (within 0.04, +-1 degree bins, 20 000 links each); Al-Hourani's two sigmoids do not
    # (by hand at 45 / 68.2 degrees: 0.756 against 0.493).
    dense, high = city.ENVIRONMENTS["dense-urban"], city.ENVIRONMENTS["highrise-urban"]
    theta_h = math.degrees(math.atan(math.tan(math.radians(theta)) * high.gamma_m / dense.gamma_m))
    f_dense = city.empirical_los_curve(dense, 20000, 3, [theta - 1.0, theta + 1.0])[1][0]
    f_high = city.empirical_los_curve(high, 20000, 3, [theta_h - 1.0, theta_h + 1.0])[1][0]
    assert abs(f_dense - f_high) < 0.04
    gap = float(city.al_hourani_los(theta, dense.a, dense.b) - city.al_hourani_los(theta_h, high.a, high.b))
    assert gap > 0.1


def test_ues_at_street_crossings_see_more_sky_and_bring_every_environment_within_rms_013():
    # Where the UEs stand matters: at the centre of a crossing (the farthest point from every
    # façade) each city has at least the LoS of street-uniform UEs in every bin (up to the
    # sampling error), and all four environments come within RMS 0.13 of Al-Hourani's sigmoid
    # (seed 1: 0.093, 0.118, 0.107, 0.093), though high-rise moves away from it (0.042 on the
    # streets). No placement holds all four closer: see the dense / high-rise scaling test.
    c = 0.5 * (EDGES[:-1] + EDGES[1:])
    for name, env in city.ENVIRONMENTS.items():
        street = city.empirical_los_curve(env, 20000, 1, EDGES)[1]
        crossing = city.empirical_los_curve(env, 20000, 1, EDGES, placement="crossing")[1]
        assert np.all(crossing >= street - 0.04), name
        assert city.rms(crossing, city.al_hourani_los(c, env.a, env.b)) < 0.13, name
    with pytest.raises(ValueError, match="placement"):
        city.empirical_los_curve(env, 10, 1, EDGES, placement="roof")
