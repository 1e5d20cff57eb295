"""Spatially correlated shadowing on the UAV-UE (A2G) link, drawn per layout and held fixed
(``channel.a2g_shadowing``; off by default, where the link is the paper's mean loss, eq. 13).

The model is the one eq. (13) averages (Al-Hourani et al., IEEE Globecom 2014): a link is in the
LoS or the NLoS group with probability P_LoS(theta) (eq. 11) and its loss is

    L = FSPL(d) + eta_xi + sigma_xi(h) X,   xi in {LoS, NLoS},  X ~ N(0, 1),

so that the mean over draws in dB is eq. (13). Al-Hourani's paper gives sigma against the
elevation angle, but its table could not be checked here, so the standard deviations are TR 36.777
Table B-3's for an aerial UE at the UAV's altitude h (the link is reciprocal: there the UAV is the
UE at height h and the ground end is the base station): ``uma_av`` LoS 4.64 exp(-0.0066 h), NLoS 6 dB;
``umi_av`` LoS max(5 exp(-0.01 h), 2), NLoS 8 dB; ``rma_av`` LoS 4.2 exp(-0.0046 h), NLoS 6 dB, for
h in the annex's aerial band up to 300 m (refused outside unless ``channel.outside_validity:
extrapolate``).

Spatial correlation (Gudmundson, Electronics Letters 27(23), 1991): two Gaussian fields, the LoS
state (as uniform numbers, LoS where u < P_LoS, TR 38.901 7.6.3.3's rule) and X, with correlation
exp(-d / d_corr) (``channel.a2g_shadowing_corr_m``, default 50 m: TR 38.901's UMa LoS-state and
NLoS shadowing distance, Tables 7.6.3.1-2 and 7.5-6) between two links of one UE whose UAV-UE
offsets differ by d metres. Each is a bank of :data:`BANK` periodic fields on a torus of
:data:`NODES` x :data:`NODES` grid nodes (circulant embedding, one FFT each); UE m reads bank k_m
at its own random offset o_m: the value of its link to a UAV at node p is
field[k_m][(p - q_m + o_m) mod NODES], q_m the UE's nearest node. So every link's shadowing moves
with the UAV (and with the UE) as Gudmundson's does; different UEs read independent windows of the
same fields (correlated only where two windows overlap by chance, at exp(-offset distance /
d_corr)); the field repeats every NODES nodes of offset (5.12 km at 20 m nodes). Everything comes
from the layout's seed (its own stream), so the shadowing is part of the layout.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload
from numpy.typing import ArrayLike, NDArray

from uavrl.core.errors import ConfigError
from uavrl.radio import channel, shadowing, tr36777
from uavrl.radio.models import AlHouraniRecord, a2g_power_w, al_hourani_link, al_hourani_received_w
from uavrl.radio.validity import HINT, require

if TYPE_CHECKING:
    from uavrl.core.config import Config
    from uavrl.world.scenario import Scenario

MODES = ("off", "uma_av", "umi_av", "rma_av")
"""``channel.a2g_shadowing``: off, or whose TR 36.777 Table B-3 sigmas."""
NODES = 256
"""Side of each periodic field (grid nodes, a power of two)."""
BANK = 4
"""Fields per quantity; each UE reads one of them."""
STREAM = 0xA25D
"""Mixed into a layout's seed: the A2G draws repeat no other stream's numbers."""
_SCENARIO = {"uma_av": tr36777.UMA, "umi_av": tr36777.UMI, "rma_av": tr36777.RMA}
_BAND_LOW_M = {"uma_av": 22.5, "umi_av": 22.5, "rma_av": 10.0}
"""Lowest height of the aerial formulas of Table B-3 (m); below it the annex uses TR 38.901's."""


class A2GShadow(NamedTuple):
    """The layout's A2G shadowing, in the form the compiled kernels take (``on`` False: none)."""

    on: bool
    uz: NDArray[np.float32]  # (BANK, NODES, NODES, 2) the LoS state's uniform number, the unit
    # Gaussian shadowing: side by side, so a link reads one cache line
    sigma_los_db: NDArray[np.float64]  # (L,) sigma_LoS at each altitude level (dB)
    sigma_nlos_db: float  # sigma_NLoS (dB)
    offsets: NDArray[np.int64]  # (T, 3) bank, x offset, y offset of each target
    mask: int  # NODES - 1


OFF = A2GShadow(
    on=False,
    uz=np.zeros((1, 1, 1, 2), np.float32),
    sigma_los_db=np.zeros(1),
    sigma_nlos_db=0.0,
    offsets=np.zeros((0, 3), np.int64),
    mask=0,
)
"""No shadowing (the paper's mean loss)."""
OFF.uz.setflags(write=False)  # read-only as a layout's, so that the kernels compile once for both


def sigma_los_db(mode: str, h_m: ArrayLike) -> NDArray[np.float64]:
    """sigma_LoS (dB) of TR 36.777 Table B-3's aerial formula at heights ``h_m`` (m)."""
    h = np.asarray(h_m, dtype=float)
    if mode == "uma_av":
        return 4.64 * np.exp(-0.0066 * h)
    if mode == "umi_av":
        return np.maximum(5.0 * np.exp(-0.01 * h), 2.0)
    return 4.2 * np.exp(-0.0046 * h)


def sigma_nlos_db(mode: str) -> float:
    """sigma_NLoS (dB) of TR 36.777 Table B-3's aerial rows."""
    return {"uma_av": 6.0, "umi_av": 8.0, "rma_av": 6.0}[mode]


def check(cfg: Config, altitudes_m: ArrayLike) -> None:
    """One-line ConfigError where ``channel.a2g_shadowing`` cannot apply to ``cfg`` at the UAV
    altitudes ``altitudes_m`` (m)."""
    ch = cfg.channel
    mode = ch.a2g_shadowing
    if mode == "off":
        return
    if ch.a2g_model != "al_hourani":
        raise ConfigError(
            "channel.a2g_shadowing",
            mode,
            f"off for channel.a2g_model {ch.a2g_model} (it has no LoS/NLoS groups)",
        )
    src = f"TR 36.777 Table B-3, {mode.replace('_av', '').upper()}-AV aerial rows"
    require(
        f"uav altitude (m) for channel.a2g_shadowing {mode}",
        altitudes_m,
        _BAND_LOW_M[mode],
        tr36777.MAX_HEIGHT_M,
        src,
        extrapolate=ch.outside_validity == "extrapolate",
    )


def periodic_fields(
    n_fields: int, nodes: int, spacing_m: float, d_corr_m: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """``n_fields`` independent periodic (nodes, nodes) unit-variance Gaussian fields whose
    correlation between nodes d metres apart on the torus (the shorter way round) is
    exp(-d / d_corr_m): circulant embedding on the torus itself (the slightly negative eigenvalues
    set to 0 and the variance rescaled to 1, as :func:`uavrl.radio.shadowing.exponential_fields`)."""
    if nodes < 2 or spacing_m <= 0 or d_corr_m <= 0:
        raise ValueError(f"torus {nodes} nodes, step {spacing_m} m, d_corr {d_corr_m} m; all must be > 0")
    k = np.minimum(np.arange(nodes), nodes - np.arange(nodes)) * spacing_m
    cov = np.exp(-np.hypot(k[:, None], k[None, :]) / d_corr_m)
    eig = np.maximum(np.fft.fft2(cov).real, 0.0)
    scale = np.sqrt(eig / (nodes * nodes))
    var = float((scale**2).sum())
    out = np.empty((n_fields, nodes, nodes))
    for i in range(0, n_fields, 2):
        w = rng.standard_normal((nodes, nodes)) + 1j * rng.standard_normal((nodes, nodes))
        y = np.fft.fft2(scale * w)
        out[i] = y.real
        if i + 1 < n_fields:
            out[i + 1] = y.imag
    return out / math.sqrt(var)


@functools.lru_cache(maxsize=8)
def _draw(seed: int, n_users: int, spacing_m: float, d_corr_m: float) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng([seed, STREAM])
    fields = periodic_fields(2 * BANK, NODES, spacing_m, d_corr_m, rng)
    uz = np.empty((BANK, NODES, NODES, 2), dtype=np.float32)
    uz[..., 0] = shadowing.standard_normal_cdf(fields[:BANK])
    uz[..., 1] = fields[BANK:]
    offsets = np.empty((n_users, 3), dtype=np.int64)
    offsets[:, 0] = rng.integers(0, BANK, n_users)
    offsets[:, 1:] = rng.integers(0, NODES, (n_users, 2))
    for a in (uz, offsets):
        a.setflags(write=False)
    return uz, offsets


def layout_draw(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """The layout's (u_los, z, per-UE offsets (M, 3)), drawn once from its seed (cached); u_los
    and z are views of the kernels' interleaved (BANK, NODES, NODES, 2) array."""
    uz, offsets = _layout_uz(scenario)
    return uz[..., 0], uz[..., 1], offsets


def _layout_uz(scenario: Scenario) -> tuple[np.ndarray, ...]:
    cfg = scenario.config
    return _draw(
        shadowing.layout_seed(scenario),
        scenario.n_users,
        float(cfg.uav.grid_cell_m),
        float(cfg.channel.a2g_shadowing_corr_m),
    )


def layout_shadow(scenario: Scenario, z_levels_m: ArrayLike, target_users: ArrayLike) -> A2GShadow:
    """The kernels' :class:`A2GShadow` of a layout for the altitude levels ``z_levels_m`` (m) and
    the targets ``target_users`` (indices of the scenario's UEs); :data:`OFF` when off."""
    cfg = scenario.config
    mode = cfg.channel.a2g_shadowing
    if mode == "off":
        return OFF
    levels = np.asarray(z_levels_m, dtype=float)
    check(cfg, levels)
    uz, offsets = _layout_uz(scenario)
    return A2GShadow(
        on=True,
        uz=uz,
        sigma_los_db=np.ascontiguousarray(sigma_los_db(mode, levels)),
        sigma_nlos_db=sigma_nlos_db(mode),
        offsets=np.ascontiguousarray(offsets[np.asarray(target_users, dtype=np.int64)]),
        mask=NODES - 1,
    )


def with_targets(shadow: A2GShadow, scenario: Scenario, target_users: ArrayLike) -> A2GShadow:
    """``shadow`` for another set of targets of the same layout."""
    if not shadow.on:
        return shadow
    _, _, offsets = layout_draw(scenario)
    return shadow._replace(offsets=np.ascontiguousarray(offsets[np.asarray(target_users, dtype=np.int64)]))


# ----------------------------------------------------------------------------- the readable formula
def path_loss_db(
    record: AlHouraniRecord,
    scenario: Scenario,
    uav_xyz_m: ArrayLike,
) -> NDArray[np.float64]:
    """(N, M) A2G path loss (dB) of every UAV (N, 3) at every UE of the layout, with its LoS
    states and shadowing: FSPL + eta_xi + sigma_xi(h) X, the group LoS where u < P_LoS(theta).

    numpy, written from the equations (the reference backend's); a UAV stands on its nearest node.
    """
    cfg = scenario.config
    mode = cfg.channel.a2g_shadowing
    uav = np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3)
    check(cfg, uav[:, 2])
    cell = float(cfg.uav.grid_cell_m)
    u_los, z, offsets = layout_draw(scenario)
    users = scenario.users_xy_m
    q = np.round(users / cell).astype(np.int64)  # (M, 2) the UEs' nodes
    p = np.round(uav[:, :2] / cell).astype(np.int64)  # (N, 2) the UAVs' nodes
    fx = (p[:, None, 0] - q[None, :, 0] + offsets[None, :, 1]) & (NODES - 1)
    fy = (p[:, None, 1] - q[None, :, 1] + offsets[None, :, 2]) & (NODES - 1)
    k = np.broadcast_to(offsets[None, :, 0], fx.shape)
    u = u_los[k, fx, fy].astype(np.float64)
    x = z[k, fx, fy].astype(np.float64)
    dx = users[None, :, 0] - uav[:, None, 0]
    dy = users[None, :, 1] - uav[:, None, 1]
    dz = uav[:, None, 2] - cfg.users.height_m
    d = channel.distance_3d_m(dx, dy, dz, record.min_distance_m)
    theta = channel.elevation_angle_deg(dz, d)
    if record.los_radians:
        theta = np.radians(theta)
    p_los = channel.los_probability(theta, record.los_a, record.los_b)
    los = u < p_los
    s_los = sigma_los_db(mode, uav[:, 2])[:, None]
    excess = np.where(los, record.eta_los_db + s_los * x, record.eta_nlos_db + sigma_nlos_db(mode) * x)
    return channel.free_space_path_loss_db(d, record.frequency_hz, record.min_distance_m) + excess


# ----------------------------------------------------------------------------- the compiled formula
def shadowed_power_w(record, shadow, k, fx, fy, iz, d2_m2, dz_m):  # noqa: ANN001, ANN201
    """Received A2G power (W) of one link with the layout's LoS state and shadowing read at bank
    ``k``, node (``fx``, ``fy``) of the fields, the UAV on altitude level ``iz``; compiled into the
    kernels for the Al-Hourani record (any other record: the model's own power, unshadowed,
    which :func:`check` never lets run with shadowing on)."""
    if isinstance(record, AlHouraniRecord):
        return _al_hourani_shadowed(record, shadow, k, fx, fy, iz, d2_m2, dz_m)
    return a2g_power_w(record, d2_m2, dz_m)


@njit(cache=True, nogil=True)
def _al_hourani_shadowed(record, shadow, k, fx, fy, iz, d2_m2, dz_m):  # noqa: ANN001, ANN202
    r = record
    d, p_los = al_hourani_link(r, d2_m2, dz_m)
    x = np.float64(shadow.uz[k, fx, fy, 1])
    if np.float64(shadow.uz[k, fx, fy, 0]) < p_los:
        excess_db = r.eta_los_db + shadow.sigma_los_db[iz] * x
    else:
        excess_db = r.eta_nlos_db + shadow.sigma_nlos_db * x
    return al_hourani_received_w(r, d, excess_db)


@njit(cache=True, nogil=True)
def _unshadowed(record, shadow, k, fx, fy, iz, d2_m2, dz_m):  # noqa: ANN001, ANN202
    return a2g_power_w(record, d2_m2, dz_m)


@overload(shadowed_power_w, jit_options={"cache": True, "nogil": True})
def _shadowed_power_w_compiled(record, shadow, k, fx, fy, iz, d2_m2, dz_m):  # noqa: ANN001, ANN202
    if getattr(record, "instance_class", None) is AlHouraniRecord:
        return _al_hourani_shadowed.py_func
    return _unshadowed.py_func


@njit(cache=True, nogil=True)
def link_power_w(record, shadow, offsets, u, ue_ix, ue_iy, ix, iy, iz, d2_m2, dz_m):  # noqa: ANN001, ANN201
    """A2G power (W) from a UAV at node (ix, iy, iz) to UE ``u`` on node (ue_ix, ue_iy), whose field
    offset is ``offsets[u]`` (bank, x, y), at squared distance ``d2_m2`` and height difference
    ``dz_m``: the shadowed formula when ``shadow.on``, else the model's compiled mean formula
    (``offsets`` is not read then)."""
    if shadow.on:
        m = shadow.mask
        fx = (ix - ue_ix + offsets[u, 1]) & m
        fy = (iy - ue_iy + offsets[u, 2]) & m
        return shadowed_power_w(record, shadow, offsets[u, 0], fx, fy, iz, d2_m2, dz_m)
    return a2g_power_w(record, d2_m2, dz_m)


__all__ = [
    "A2GShadow",
    "BANK",
    "MODES",
    "NODES",
    "OFF",
    "HINT",
    "check",
    "layout_draw",
    "layout_shadow",
    "link_power_w",
    "path_loss_db",
    "periodic_fields",
    "shadowed_power_w",
    "sigma_los_db",
    "sigma_nlos_db",
    "with_targets",
]
