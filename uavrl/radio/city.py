"""A procedural city of ITU-R P.1410's statistical model, and line of sight through it by geometry.

ITU-R P.1410 describes a built-up area by three numbers: alpha, the fraction of the land covered
by buildings; beta, the mean number of buildings per km^2; gamma, the scale (m) of the Rayleigh
distribution of building heights, p(h) = h / gamma^2 exp(-h^2 / (2 gamma^2)). Its city is a
Manhattan grid of square buildings of side W = 1000 sqrt(alpha / beta) m repeating every
P = 1000 / sqrt(beta) m (streets S = P - W wide). Al-Hourani, Kandeepan and Lardner (IEEE WCL
3(6), 2014) fitted their sigmoid P_LoS(theta) = 1 / (1 + a exp(-b (theta - a))) to links through
such cities; their four environments are :data:`ENVIRONMENTS`.

:func:`make_city` draws the heights from a seed; :func:`line_of_sight` walks each ground-to-air
segment through the grid's cells (Amanatides and Woo's traversal, compiled with numba) and
tests it against the one building of each cell it crosses: blocked where the segment enters the
building's footprint below its roof. A segment is climbing, so its lowest point over a footprint
is where it enters it, and the walk ends once the segment is above the tallest roof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Environment:
    """ITU-R P.1410 parameters and Al-Hourani's sigmoid fitted to them."""

    name: str
    alpha: float  # built-up fraction
    beta: float  # buildings per km^2
    gamma_m: float  # Rayleigh scale of the heights (m)
    a: float  # Al-Hourani's a
    b: float  # Al-Hourani's b


ENVIRONMENTS: dict[str, Environment] = {
    e.name: e
    for e in (
        Environment("suburban", 0.1, 750.0, 8.0, 4.88, 0.43),
        Environment("urban", 0.3, 500.0, 15.0, 9.61, 0.16),
        Environment("dense-urban", 0.5, 300.0, 20.0, 12.08, 0.11),
        Environment("highrise-urban", 0.5, 300.0, 50.0, 27.23, 0.08),
    )
}
"""Al-Hourani, Kandeepan, Lardner 2014, Table I: (alpha, beta, gamma) and the fitted (a, b)."""


@dataclass(frozen=True)
class City:
    """Square buildings on a Manhattan grid: building (i, j) covers
    [x0 + i P, x0 + i P + W] x [y0 + j P, y0 + j P + W] (m) up to ``heights_m[i, j]``."""

    x0_m: float
    y0_m: float
    period_m: float  # P = 1000 / sqrt(beta)
    width_m: float  # W = 1000 sqrt(alpha / beta)
    heights_m: NDArray[np.float64]  # (n, n)

    @property
    def size_m(self) -> float:
        """The side of the city's square (m): its blocks times their period."""
        return self.heights_m.shape[0] * self.period_m

    def on_street(self, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point (..., 2) (m) lies outside every footprint."""
        xy = np.asarray(xy_m, dtype=float)
        u = np.mod(xy[..., 0] - self.x0_m, self.period_m)
        v = np.mod(xy[..., 1] - self.y0_m, self.period_m)
        return (u > self.width_m) | (v > self.width_m)


def make_city(alpha: float, beta_per_km2: float, gamma_m: float, size_m: float, seed: int) -> City:
    """A P.1410 city about ``size_m`` wide centred on the origin, heights Rayleigh(gamma) from ``seed``.

    Args:
        alpha: built-up fraction, 0 < alpha < 1.
        beta_per_km2: buildings per km^2, > 0.
        gamma_m: Rayleigh scale of the heights (m), > 0.
        size_m: side of the city (m); rounded up to whole periods.
        seed: the heights' seed.
    """
    for name, value, ok in (
        ("alpha", alpha, 0.0 < alpha < 1.0),
        ("beta", beta_per_km2, beta_per_km2 > 0.0),
        ("gamma", gamma_m, gamma_m > 0.0),
        ("size", size_m, size_m > 0.0),
    ):
        if not (ok and math.isfinite(value)):
            raise ValueError(f"city {name} = {value!r}; allowed: alpha in (0, 1), beta, gamma, size > 0")
    period = 1000.0 / math.sqrt(beta_per_km2)
    width = 1000.0 * math.sqrt(alpha / beta_per_km2)
    n = int(math.ceil(size_m / period))
    heights = np.random.default_rng(seed).rayleigh(gamma_m, size=(n, n))
    return City(-0.5 * n * period, -0.5 * n * period, period, width, heights)


@njit(cache=True, nogil=True)
def _blocked(x0, y0, z0, x1, y1, z1, cx0, cy0, period, width, heights, h_max):  # noqa: ANN001, ANN202
    n = heights.shape[0]
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    # cell of the start, and the traversal's steps (Amanatides and Woo 1987)
    fx, fy = (x0 - cx0) / period, (y0 - cy0) / period
    i, j = int(math.floor(fx)), int(math.floor(fy))
    step_i = 1 if dx > 0 else -1
    step_j = 1 if dy > 0 else -1
    big = 1e300
    if dx != 0.0:
        next_x = cx0 + (i + (1 if dx > 0 else 0)) * period
        t_max_x = (next_x - x0) / dx
        t_dx = period / abs(dx)
    else:
        t_max_x, t_dx = big, big
    if dy != 0.0:
        next_y = cy0 + (j + (1 if dy > 0 else 0)) * period
        t_max_y = (next_y - y0) / dy
        t_dy = period / abs(dy)
    else:
        t_max_y, t_dy = big, big
    t_cell = 0.0
    while t_cell <= 1.0:
        if z0 + dz * t_cell > h_max:
            return False
        if 0 <= i < n and 0 <= j < n:
            # the segment against the footprint of building (i, j): slabs in x and y
            bx0 = cx0 + i * period
            by0 = cy0 + j * period
            lo, hi = 0.0, 1.0
            inside = True
            if dx != 0.0:
                ta = (bx0 - x0) / dx
                tb = (bx0 + width - x0) / dx
                lo = max(lo, min(ta, tb))
                hi = min(hi, max(ta, tb))
            elif not (bx0 <= x0 <= bx0 + width):
                inside = False
            if dy != 0.0:
                ta = (by0 - y0) / dy
                tb = (by0 + width - y0) / dy
                lo = max(lo, min(ta, tb))
                hi = min(hi, max(ta, tb))
            elif not (by0 <= y0 <= by0 + width):
                inside = False
            if inside and lo <= hi and z0 + dz * lo < heights[i, j]:
                return True
        if t_max_x < t_max_y:
            t_cell = t_max_x
            t_max_x += t_dx
            i += step_i
        else:
            t_cell = t_max_y
            t_max_y += t_dy
            j += step_j
    return False


@njit(cache=True, nogil=True)
def _los_many(ground, air, cx0, cy0, period, width, heights, h_max, out):  # noqa: ANN001, ANN202
    for k in range(ground.shape[0]):
        out[k] = not _blocked(
            ground[k, 0], ground[k, 1], ground[k, 2], air[k, 0], air[k, 1], air[k, 2],
            cx0, cy0, period, width, heights, h_max,
        )  # fmt: skip


def line_of_sight(city: City, ground_xyz_m: ArrayLike, air_xyz_m: ArrayLike) -> NDArray[np.bool_]:
    """(K,) whether the segment from each ground point to its air point (K, 3) (m) clears every
    building; the air point must be higher than the ground point. Outside the city, no buildings."""
    g = np.ascontiguousarray(np.asarray(ground_xyz_m, dtype=float).reshape(-1, 3))
    a = np.ascontiguousarray(np.asarray(air_xyz_m, dtype=float).reshape(-1, 3))
    if g.shape != a.shape:
        raise ValueError(f"ground points {g.shape} and air points {a.shape} differ in shape")
    if np.any(a[:, 2] <= g[:, 2]):
        raise ValueError("every air point must be higher than its ground point")
    out = np.empty(len(g), dtype=np.bool_)
    h = np.ascontiguousarray(city.heights_m)
    _los_many(g, a, city.x0_m, city.y0_m, city.period_m, city.width_m, h, float(h.max()), out)
    return out


PLACEMENTS = ("street", "crossing")
"""Where :func:`sample_links` puts the ground end of a link."""


def sample_links(
    city: City,
    n_links: int,
    rng: np.random.Generator,
    *,
    ground_height_m: float = 1.5,
    altitude_m: tuple[float, float] = (100.0, 500.0),
    elevation_deg: tuple[float, float] = (5.0, 90.0),
    region_m: float = 500.0,
    placement: str = "street",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Random ground-to-air links: a ground point ``ground_height_m`` (m) high within ``region_m``
    (m) of the centre, an altitude uniform in ``altitude_m`` (m), an elevation angle uniform in
    ``elevation_deg`` (degrees) and a uniform
    azimuth. ``placement``: ``street`` (uniform over the streets) or ``crossing`` (the centre of
    a street crossing, the point farthest from every façade). Returns (ground (K, 3), air (K, 3),
    elevation (K,) degrees)."""
    if placement not in PLACEMENTS:
        raise ValueError(f"placement = {placement!r}; allowed: one of {', '.join(PLACEMENTS)}")
    if placement == "crossing":
        half = int(region_m // city.period_m)
        n = city.heights_m.shape[0]
        k = rng.integers(-half, half, size=(n_links, 2)) + n // 2
        mid = city.width_m + 0.5 * (city.period_m - city.width_m)
        ground_xy = np.column_stack([city.x0_m, city.y0_m]) + k * city.period_m + mid
    else:
        pts: list[NDArray[np.float64]] = []
        have = 0
        while have < n_links:
            xy = rng.uniform(-region_m, region_m, size=(2 * n_links, 2))
            xy = xy[city.on_street(xy)]
            pts.append(xy)
            have += len(xy)
        ground_xy = np.concatenate(pts)[:n_links]
    theta = rng.uniform(*elevation_deg, size=n_links)
    alt = rng.uniform(*altitude_m, size=n_links)
    phi = rng.uniform(0.0, 2.0 * math.pi, size=n_links)
    r = (alt - ground_height_m) / np.tan(np.radians(theta))
    air = np.column_stack([ground_xy[:, 0] + r * np.cos(phi), ground_xy[:, 1] + r * np.sin(phi), alt])
    ground = np.column_stack([ground_xy, np.full(n_links, ground_height_m)])
    return ground, air, theta


def empirical_los_curve(
    env: Environment,
    n_links: int,
    seed: int,
    bin_edges_deg: ArrayLike,
    ground_height_m: float = 1.5,
    placement: str = "street",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """The fraction of links in line of sight per elevation bin in a city of ``env`` drawn from
    ``seed``, the ground ends placed as ``placement`` says (:func:`sample_links`). Returns (bin
    centres (deg), LoS fraction, links per bin)."""
    edges = np.asarray(bin_edges_deg, dtype=float)
    rng = np.random.default_rng(seed)
    # wide enough that the lowest link leaves the city above every roof only when it is
    size = 2.0 * (500.0 + 500.0 / math.tan(math.radians(max(edges[0], 1.0)))) + 1000.0
    size = min(size, 15000.0)
    city = make_city(env.alpha, env.beta, env.gamma_m, size, seed)
    ground, air, theta = sample_links(
        city,
        n_links,
        rng,
        ground_height_m=ground_height_m,
        elevation_deg=(edges[0], edges[-1]),
        placement=placement,
    )
    los = line_of_sight(city, ground, air)
    idx = np.clip(np.digitize(theta, edges) - 1, 0, len(edges) - 2)
    counts = np.bincount(idx, minlength=len(edges) - 1)
    hits = np.bincount(idx, weights=los.astype(float), minlength=len(edges) - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return centres, hits / np.maximum(counts, 1), counts


def al_hourani_los(theta_deg: ArrayLike, a: float, b: float) -> NDArray[np.float64]:
    """1 / (1 + a exp(-b (theta - a))), theta in degrees (Al-Hourani 2014)."""
    t = np.asarray(theta_deg, dtype=float)
    return 1.0 / (1.0 + a * np.exp(-b * (t - a)))


def fit_sigmoid(
    centres_deg: ArrayLike, fraction: ArrayLike, counts: ArrayLike, start: tuple[float, float] = (10.0, 0.2)
) -> tuple[float, float]:
    """(a, b) of Al-Hourani's sigmoid fitted to an empirical LoS curve by least squares, each bin
    weighted by its binomial standard error (bins with no link left out)."""
    from scipy.optimize import curve_fit

    c = np.asarray(centres_deg, dtype=float)
    f = np.asarray(fraction, dtype=float)
    n = np.asarray(counts, dtype=float)
    keep = n > 0
    sigma = np.sqrt(np.clip(f * (1 - f), 0.02, None) / np.maximum(n, 1))[keep]
    (a, b), _ = curve_fit(
        lambda t, a, b: al_hourani_los(t, a, b),
        c[keep],
        f[keep],
        p0=start,
        sigma=sigma,
        bounds=([0.1, 1e-3], [80.0, 2.0]),
    )
    return float(a), float(b)


def rms(x: ArrayLike, y: ArrayLike) -> float:
    """Root mean square of x - y."""
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    return float(np.sqrt(np.mean(d * d)))


def p1410_los_probability(
    theta_deg: ArrayLike,
    h_tx_m: ArrayLike,
    alpha: float,
    beta_per_km2: float,
    gamma_m: float,
    h_rx_m: float = 1.5,
) -> NDArray[np.float64]:
    """ITU-R P.1410's closed form for the LoS probability of a ground-to-air link (the form
    Al-Hourani et al. start from):

        P_LoS = prod_{n=0}^{m-1} [1 - exp(-(h_tx - (n + 1/2)(h_tx - h_rx)/m)^2 / (2 gamma^2))],
        m = floor(r sqrt(alpha beta)), r = (h_tx - h_rx) / tan(theta) the ground distance in km.

    It assumes the ray crosses sqrt(alpha beta) buildings per km, at evenly spaced points (the
    n-th at (n + 1/2) r / m from the air end), each of an independent Rayleigh(gamma) height; with
    m = 0 (r sqrt(alpha beta) < 1) nothing is crossed and P_LoS = 1.

    Args:
        theta_deg: elevation angles (degrees), in (0, 90].
        h_tx_m: air-end altitudes (m), broadcast with ``theta_deg``; above ``h_rx_m``.
        alpha, beta_per_km2, gamma_m: P.1410's built-up fraction, buildings per km^2, and
            Rayleigh scale of the heights (m).
        h_rx_m: the ground end's height (m).
    """
    t, h = np.broadcast_arrays(np.asarray(theta_deg, dtype=float), np.asarray(h_tx_m, dtype=float))
    r_km = (h - h_rx_m) / np.tan(np.radians(t)) / 1000.0
    m = np.floor(r_km * math.sqrt(alpha * beta_per_km2) + 1e-12).astype(np.int64)
    m_max = int(m.max()) if m.size else 0
    out = np.ones(t.shape)
    for n in range(m_max):
        live = m > n
        mm = np.where(live, m, 1)
        z = h - (n + 0.5) * (h - h_rx_m) / mm
        term = 1.0 - np.exp(-(z * z) / (2.0 * gamma_m * gamma_m))
        out = np.where(live, out * term, out)
    return out


def p1410_los_curve(
    env: Environment,
    n_links: int,
    seed: int,
    bin_edges_deg: ArrayLike,
    *,
    ground_height_m: float = 1.5,
    altitude_m: tuple[float, float] = (100.0, 500.0),
) -> NDArray[np.float64]:
    """The closed form of :func:`p1410_los_probability` averaged per elevation bin over links
    drawn as :func:`sample_links` draws them (elevation uniform over the bins, degrees; altitude
    uniform in ``altitude_m``, m), so it compares bin by bin with :func:`empirical_los_curve`."""
    edges = np.asarray(bin_edges_deg, dtype=float)
    rng = np.random.default_rng(seed)
    theta = rng.uniform(edges[0], edges[-1], size=n_links)
    alt = rng.uniform(*altitude_m, size=n_links)
    p = p1410_los_probability(theta, alt, env.alpha, env.beta, env.gamma_m, ground_height_m)
    idx = np.clip(np.digitize(theta, edges) - 1, 0, len(edges) - 2)
    counts = np.bincount(idx, minlength=len(edges) - 1)
    return np.bincount(idx, weights=p, minlength=len(edges) - 1) / np.maximum(counts, 1)
