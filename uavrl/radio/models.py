"""Channel models as strategies: each one defined once, here, and chosen by a config field.

An **A2G model** (``channel.a2g_model``: the UAV-to-UE link) is an :class:`A2GModel`, three
things in one place:

- a **parameter record**, a NamedTuple of numbers built from the config by ``record(cfg)``;
  the compiled kernels take it as it is (numba types a NamedTuple field by field), so every
  parameter travels by name. Every record has ``tx_power_w``, ``tx_gain``, ``rx_gain`` and
  ``min_distance_m``;
- the **readable formula** ``path_loss_db(record, dx_m, dy_m, dz_m)`` in numpy, written with the
  equation functions of :mod:`uavrl.radio.channel`; the received power (eq. 14) follows from it the
  same way for every model (:meth:`A2GModel.power_w`), and the reference backend
  (:func:`uavrl.engine.reference.uav_power_w`) evaluates that;
- the **compiled formula** ``compiled(record, d2_m2, dz_m)``: the received power (W) of one link
  in linear units, a plain scalar function that numba compiles into the fast kernels wherever
  they call :func:`a2g_power_w` (chosen by the record's type when the kernel is compiled). It
  is tested equal to the readable one.

A **G2G model** (``channel.g2g_model``: the TBS-to-UE link) is a :class:`G2GModel`: a record and
a readable formula only. The TBSs never move, so their power is computed once per deployment
in numpy, by the reference and the fast backend alike.

Adding a model: write its record, ``record(cfg)`` and the formula(s) below and add it to
``A2G_MODELS`` (or ``G2G_MODELS``); the config field accepts every name in the registry. Then
add one test of the formula against independently computed numbers (``tests/test_channel.py``
has the Al-Hourani ones). The fast == reference tests take any model through the config.
Numba's cache does not see edits to a compiled formula from the kernels that call it: after
changing one, delete the ``*.nbi`` / ``*.nbc`` files under ``uavrl/__pycache__``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba.extending import overload, register_jitable
from numpy.typing import ArrayLike, NDArray

from uavrl.core.config import A2G_MODEL_NAMES, G2G_MODEL_NAMES
from uavrl.core.errors import ConfigError, did_you_mean
from uavrl.radio import channel, g2g_3gpp

if TYPE_CHECKING:
    from uavrl.core.config import Config

Array = NDArray[np.float64]

_LN10_OVER_10 = math.log(10.0) / 10.0
_RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class A2GModel:
    """An air-to-ground channel model: its record, readable formula and compiled formula."""

    name: str
    doc: str
    record_type: type
    record: Callable[[Config], Any]
    """Parameter record of the model for a config (a NamedTuple of ``record_type``)."""
    path_loss_db: Callable[..., Array]
    """``(record, dx_m, dy_m, dz_m) -> mean path loss (dB)``, numpy, broadcasting."""
    compiled: Callable[[Any, float, float], float]
    """``(record, d2_m2, dz_m) -> received power (W)`` for one link; compiled into the kernels
    (numba's overload needs exactly these argument names)."""
    summary: Callable[[Any], str] | None = None
    """``record -> one line`` of the parameters for reports; default: every field by name."""

    def describe(self, record: Any) -> str:
        """The model's parameters in one line (units in the text or the field names)."""
        if self.summary is not None:
            return self.summary(record)
        skip = ("tx_power_w", "frequency_hz", "friis_w_m2")  # printed with the radio line
        return ", ".join(f"{k} = {v:g}" for k, v in record._asdict().items() if k not in skip)

    def power_w(self, record: Any, dx_m: ArrayLike, dy_m: ArrayLike, dz_m: ArrayLike) -> Array:
        """Received A2G power (W), eq. (14) on the model's path loss; numpy, broadcasting."""
        loss = self.path_loss_db(record, dx_m, dy_m, dz_m)
        tx_dbm = channel.watt_to_dbm(record.tx_power_w)
        return channel.dbm_to_watt(channel.received_power_dbm(tx_dbm, loss, record.tx_gain, record.rx_gain))


@dataclass(frozen=True)
class G2GModel:
    """A ground-to-ground (TBS) channel model: its record and readable formula."""

    name: str
    doc: str
    record: Callable[[Config], Any]
    received_power_dbm: Callable[..., Array]
    """``(record, distance_m) -> received power (dBm)``, numpy, broadcasting."""


# ----------------------------------------------------------------------------- Al-Hourani (the paper)
class AlHouraniRecord(NamedTuple):
    """Parameters of the paper's A2G model (eq. 4, 11-14; Al-Hourani et al. 2014)."""

    tx_power_w: float  # P_t (W)
    tx_gain: float  # G_t (linear)
    rx_gain: float  # G_r (linear)
    min_distance_m: float  # distances are floored here (m)
    frequency_hz: float  # f_c (Hz)
    los_a: float  # a (alpha) of P_LoS
    los_b: float  # b (beta) of P_LoS
    eta_los_db: float  # mean excess loss of the LoS link (dB)
    eta_nlos_db: float  # mean excess loss of the NLoS link (dB)
    los_radians: bool  # theta enters P_LoS in radians (channel.los_angle_unit = radians)
    friis_w_m2: float  # P_t G_t G_r (c / 4 pi f)^2: the free-space power is friis / d^2 (W m^2)


def al_hourani_record(
    *,
    tx_power_w: float,
    frequency_hz: float,
    los_a: float,
    los_b: float,
    eta_los_db: float,
    eta_nlos_db: float,
    tx_gain: float = 1.0,
    rx_gain: float = 1.0,
    min_distance_m: float = channel.DEFAULT_MIN_DISTANCE_M,
    los_angle_unit: str = "degrees",
) -> AlHouraniRecord:
    """The record from the physical parameters: transmit power (W), carrier frequency (Hz), the
    P_LoS constants a and b (of theta in ``los_angle_unit``), the excess losses (dB), linear gains,
    the least link distance (m)."""
    if los_angle_unit not in ("degrees", "radians"):
        raise ValueError(f"los_angle_unit {los_angle_unit!r}; allowed: degrees, radians")
    lam = float(channel.wavelength_m(frequency_hz))
    return AlHouraniRecord(
        tx_power_w=float(tx_power_w),
        tx_gain=float(tx_gain),
        rx_gain=float(rx_gain),
        min_distance_m=float(min_distance_m),
        frequency_hz=float(frequency_hz),
        los_a=float(los_a),
        los_b=float(los_b),
        eta_los_db=float(eta_los_db),
        eta_nlos_db=float(eta_nlos_db),
        los_radians=los_angle_unit == "radians",
        friis_w_m2=tx_power_w * tx_gain * rx_gain * (lam / (4.0 * math.pi)) ** 2,
    )


def _al_hourani_from_config(cfg: Config) -> AlHouraniRecord:
    ch = cfg.channel
    return al_hourani_record(
        tx_power_w=cfg.uav.tx_power_w,
        frequency_hz=ch.carrier_frequency_hz,
        los_a=ch.los_a,
        los_b=ch.los_b,
        eta_los_db=ch.eta_los_db,
        eta_nlos_db=ch.eta_nlos_db,
        tx_gain=ch.tx_gain,
        rx_gain=ch.rx_gain,
        min_distance_m=ch.min_distance_m,
        los_angle_unit=ch.los_angle_unit,
    )


def _al_hourani_path_loss_db(r: AlHouraniRecord, dx_m: ArrayLike, dy_m: ArrayLike, dz_m: ArrayLike) -> Array:
    """Eq. (13) at the distance of eq. (4) and the elevation angle of eq. (11) (dB)."""
    d = channel.distance_3d_m(dx_m, dy_m, dz_m, r.min_distance_m)
    theta = channel.elevation_angle_deg(dz_m, d)
    if r.los_radians:
        theta = np.radians(theta)
    return channel.a2g_path_loss_db(
        d, theta, r.frequency_hz, r.los_a, r.los_b, r.eta_los_db, r.eta_nlos_db, r.min_distance_m
    )


@register_jitable(cache=True, nogil=True)
def al_hourani_link(record, d2_m2, dz_m):  # noqa: ANN001, ANN201 (numba-compiled scalar formula)
    """``(d, P_LoS)`` of one Al-Hourani link at squared 3D distance ``d2_m2`` (m^2) and height
    difference ``dz_m`` (m): the distance (m, at least ``min_distance_m``) and the LoS probability
    of eq. (11)-(12) at its elevation angle (in the record's angle unit). Plain Python from Python,
    compiled into the kernel that calls it; shared by the mean formula and the shadowed one."""
    r = record
    d = math.sqrt(d2_m2)
    if d < r.min_distance_m:
        d = r.min_distance_m
    ratio = dz_m / d
    if ratio > 1.0:
        ratio = 1.0
    theta = math.asin(ratio)
    if not r.los_radians:
        theta *= _RAD_TO_DEG
    a = r.los_a
    p_los = 1.0 / (1.0 + a * math.exp(-r.los_b * (theta - a)))
    return d, p_los


@register_jitable(cache=True, nogil=True)
def al_hourani_received_w(record, d_m, excess_db):  # noqa: ANN001, ANN201 (numba-compiled scalar formula)
    """P_t G_t G_r (c / 4 pi f d)^2 10^(-excess / 10) (W) at distance ``d_m`` (m) with the excess
    loss ``excess_db`` (dB) over free space."""
    return record.friis_w_m2 / (d_m * d_m) * math.exp(-_LN10_OVER_10 * excess_db)


def _al_hourani_power_w(record, d2_m2, dz_m):  # noqa: ANN001, ANN202 (numba-compiled scalar formula)
    """P_t G_t G_r (c / 4 pi f d)^2 10^(-excess / 10) (W): eq. (13)-(14) without the dB round trips."""
    r = record
    d, p_los = al_hourani_link(r, d2_m2, dz_m)
    excess_db = r.eta_nlos_db + p_los * (r.eta_los_db - r.eta_nlos_db)
    return al_hourani_received_w(r, d, excess_db)


def _al_hourani_summary(r: AlHouraniRecord) -> str:
    unit = "radians" if r.los_radians else "degrees"
    return (
        f"P_LoS a = {r.los_a:g}, b = {r.los_b:g} (theta in {unit}); excess loss eta_LoS = "
        f"{r.eta_los_db:g} dB, eta_NLoS = {r.eta_nlos_db:g} dB"
    )


AL_HOURANI = A2GModel(
    name="al_hourani",
    doc="the paper's: free space plus the P_LoS-weighted mean excess loss, eq. 11-13",
    record_type=AlHouraniRecord,
    record=_al_hourani_from_config,
    path_loss_db=_al_hourani_path_loss_db,
    compiled=_al_hourani_power_w,
    summary=_al_hourani_summary,
)


# ----------------------------------------------------------------------------- free space (an ablation)
class FreeSpaceRecord(NamedTuple):
    """Parameters of the free-space A2G model (Friis; no LoS/NLoS excess loss)."""

    tx_power_w: float  # P_t (W)
    tx_gain: float  # G_t (linear)
    rx_gain: float  # G_r (linear)
    min_distance_m: float  # distances are floored here (m)
    frequency_hz: float  # f_c (Hz)
    friis_w_m2: float  # P_t G_t G_r (c / 4 pi f)^2: the received power is friis / d^2 (W m^2)


def _free_space_from_config(cfg: Config) -> FreeSpaceRecord:
    ch = cfg.channel
    lam = float(channel.wavelength_m(ch.carrier_frequency_hz))
    tx = cfg.uav.tx_power_w
    return FreeSpaceRecord(
        tx_power_w=float(tx),
        tx_gain=float(ch.tx_gain),
        rx_gain=float(ch.rx_gain),
        min_distance_m=float(ch.min_distance_m),
        frequency_hz=float(ch.carrier_frequency_hz),
        friis_w_m2=tx * ch.tx_gain * ch.rx_gain * (lam / (4.0 * math.pi)) ** 2,
    )


def _free_space_path_loss_db(r: FreeSpaceRecord, dx_m: ArrayLike, dy_m: ArrayLike, dz_m: ArrayLike) -> Array:
    """20 log10(4 pi f d / c) at the 3D distance of eq. (4) (dB)."""
    d = channel.distance_3d_m(dx_m, dy_m, dz_m, r.min_distance_m)
    return channel.free_space_path_loss_db(d, r.frequency_hz, r.min_distance_m)


def _free_space_power_w(record, d2_m2, dz_m):  # noqa: ANN001, ANN202 (numba-compiled scalar formula)
    """P_t G_t G_r (c / 4 pi f d)^2 (W)."""
    d = math.sqrt(d2_m2)
    if d < record.min_distance_m:
        d = record.min_distance_m
    return record.friis_w_m2 / (d * d)


FREE_SPACE = A2GModel(
    name="free_space",
    doc="Friis only: every link line of sight, no excess loss",
    record_type=FreeSpaceRecord,
    record=_free_space_from_config,
    path_loss_db=_free_space_path_loss_db,
    compiled=_free_space_power_w,
)


# ----------------------------------------------------------------------------- two-ray ground (G2G)
class TwoRayRecord(NamedTuple):
    """Parameters of the TBS link (eq. 6-7)."""

    tx_power_w: float  # P_t of a TBS (W)
    tx_gain: float  # G_t (linear)
    rx_gain: float  # G_r (linear)
    tx_height_m: float  # h_t (m)
    rx_height_m: float  # h_r (m)
    frequency_hz: float  # f_c (Hz)
    min_distance_m: float  # distances are floored here (m)


def _two_ray_from_config(cfg: Config) -> TwoRayRecord:
    ch = cfg.channel
    return TwoRayRecord(
        tx_power_w=cfg.tbs.tx_power_w,
        tx_gain=ch.tx_gain,
        rx_gain=ch.rx_gain,
        tx_height_m=cfg.tbs.height_m,
        rx_height_m=cfg.users.height_m,
        frequency_hz=ch.carrier_frequency_hz,
        min_distance_m=ch.min_distance_m,
    )


def _two_ray_dbm(r: TwoRayRecord, distance_m: ArrayLike) -> Array:
    return channel.watt_to_dbm(_two_ray_w(r, distance_m))


def _two_ray_w(r: TwoRayRecord, distance_m: ArrayLike) -> Array:
    return channel.two_ray_received_power_w(
        r.tx_power_w,
        r.tx_gain,
        r.rx_gain,
        r.tx_height_m,
        r.rx_height_m,
        r.frequency_hz,
        distance_m,
        r.min_distance_m,
    )


def _two_ray_crossover_dbm(r: TwoRayRecord, distance_m: ArrayLike) -> Array:
    """The two-ray power, capped by free space (ns-2 ``TwoRayGround``: Friis below the crossover)."""
    friis = channel.free_space_received_power_w(
        r.tx_power_w, r.tx_gain, r.rx_gain, r.frequency_hz, distance_m, r.min_distance_m
    )
    return channel.watt_to_dbm(np.minimum(_two_ray_w(r, distance_m), friis))


TWO_RAY = G2GModel(
    name="two_ray",
    doc="eq. 6-7 at every distance (the paper)",
    record=_two_ray_from_config,
    received_power_dbm=_two_ray_dbm,
)
TWO_RAY_CROSSOVER = G2GModel(
    name="two_ray_crossover",
    doc="free space below the crossover distance 4 pi h_t h_r / lambda, two-ray beyond",
    record=_two_ray_from_config,
    received_power_dbm=_two_ray_crossover_dbm,
)


# ----------------------------------------------------------------------------- TR 38.901 (TBS-UE)
def _tr38901(name: str, scenario: int, what: str) -> G2GModel:
    return G2GModel(
        name=name,
        doc=f"TR 38.901 {what}: LoS-probability-weighted mean path loss (Tables 7.4.1-1, 7.4.2-1)",
        record=lambda cfg: g2g_3gpp.record_from_config(cfg, scenario),
        received_power_dbm=lambda r, d: g2g_3gpp.received_power_dbm(r, d, name),
    )


TR38901_UMA = _tr38901("tr38901_uma", g2g_3gpp.UMA, "UMa (TBS at 25 m)")
TR38901_UMI = _tr38901("tr38901_umi", g2g_3gpp.UMI, "UMi-Street Canyon (TBS at 10 m)")
TR38901_RMA = _tr38901("tr38901_rma", g2g_3gpp.RMA, "RMa (TBS at 10-150 m)")


# ----------------------------------------------------------------------------- registries
A2G_MODELS: dict[str, A2GModel] = {m.name: m for m in (AL_HOURANI, FREE_SPACE)}
"""Every A2G model by its ``channel.a2g_model`` name."""

G2G_MODELS: dict[str, G2GModel] = {
    m.name: m for m in (TWO_RAY, TWO_RAY_CROSSOVER, TR38901_UMA, TR38901_UMI, TR38901_RMA)
}
"""Every G2G model by its ``channel.g2g_model`` name."""

for _kind, _registry, _names in (("A2G", A2G_MODELS, A2G_MODEL_NAMES), ("G2G", G2G_MODELS, G2G_MODEL_NAMES)):
    if tuple(_registry) != _names:  # the configuration checks a name against its own list
        raise RuntimeError(
            f"the {_kind} models {tuple(_registry)} differ from the names the configuration accepts "
            f"{_names}: name a new model in uavrl.core.config.{_kind}_MODEL_NAMES too"
        )

_COMPILED_BY_RECORD = {m.record_type: m.compiled for m in A2G_MODELS.values()}


def _lookup(kind: str, registry: dict[str, Any], name: str) -> Any:
    if name not in registry:
        allowed = "one of: " + ", ".join(registry) + did_you_mean(str(name), registry)
        raise ConfigError(f"channel.{kind}_model", name, allowed)
    return registry[name]


def a2g_model(cfg: Config) -> A2GModel:
    """The A2G model ``cfg.channel.a2g_model`` names (ConfigError for an unknown name)."""
    return _lookup("a2g", A2G_MODELS, cfg.channel.a2g_model)


def g2g_model(cfg: Config) -> G2GModel:
    """The G2G model ``cfg.channel.g2g_model`` names (ConfigError for an unknown name)."""
    return _lookup("g2g", G2G_MODELS, cfg.channel.g2g_model)


def a2g_power_w(record: Any, d2_m2: float, dz_m: float) -> float:
    """Received A2G power (W) of one link at squared 3D distance ``d2_m2`` and height difference
    ``dz_m``, by the compiled formula of the model whose record this is.

    Inside a numba kernel the formula is picked by the record's type when the kernel compiles
    (no branch at run time); from Python it runs the same function uncompiled.
    """
    return _COMPILED_BY_RECORD[type(record)](record, d2_m2, dz_m)


@overload(a2g_power_w, jit_options={"cache": True, "nogil": True})
def _a2g_power_w_compiled(record, d2_m2, dz_m):  # noqa: ANN001, ANN202 (numba typing hook)
    formula = _COMPILED_BY_RECORD.get(getattr(record, "instance_class", None))
    if formula is None:
        raise TypeError(f"no A2G model has the record type {record}")
    return formula
