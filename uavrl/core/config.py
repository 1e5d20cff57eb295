"""Configuration: frozen dataclasses, named presets, YAML load/save and validation.

Every field carries its allowed range in its metadata; :func:`validate` checks all of them and the
relations between fields, raising :class:`~uavrl.core.errors.ConfigError` naming the field, the value
and the allowed range. Units are in the field names (``_m`` metres, ``_hz`` Hz, ``_db`` dB,
``_dbm_per_hz`` dBm/Hz, ``_w`` watts, ``_bps`` bit/s, ``_mps`` m/s).

The ``paper`` preset follows Zhao, Ota and Dong (the interpretations taken where the paper is
unclear are listed in ``docs/fidelity.md``); ``suburban``, ``urban``, ``dense-urban`` and
``highrise-urban`` take the A2G parameters (a, b, eta_LoS, eta_NLoS) of Al-Hourani, Kandeepan and
Lardner, "Optimal LAP altitude for maximum coverage", IEEE Wireless Commun. Lett. 3(6), 2014, and
are otherwise equal to ``paper``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from uavrl.core.checks import (  # noqa: F401  (the field checks, importable from here as before)
    NONNEGATIVE,
    POSITIVE,
    BinaryVector,
    Choice,
    Flag,
    ListOf,
    Number,
    NumberVector,
    check_fields,
)
from uavrl.core.errors import ConfigError, did_you_mean, unknown_key_error
from uavrl.core.io import atomic_write_text
from uavrl.core.powers import realistic_power_overrides
from uavrl.core.safe_yaml import read_mapping

A2G_MODEL_NAMES = ("al_hourani", "free_space")
"""The A2G channel models ``channel.a2g_model`` accepts: the keys of :data:`uavrl.radio.models.A2G_MODELS`
(which refuses to load where they differ), named here so that the configuration needs no radio module."""
G2G_MODEL_NAMES = ("two_ray", "two_ray_crossover", "tr38901_uma", "tr38901_umi", "tr38901_rma")
"""The G2G channel models ``channel.g2g_model`` accepts: the keys of :data:`uavrl.radio.models.G2G_MODELS`."""


def _f(default: Any, check: Any, doc: str) -> Any:
    return field(default=default, metadata={"check": check, "doc": doc})


# ----------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class ChannelConfig:
    """Radio parameters shared by the A2G and G2G links (paper Table I)."""

    carrier_frequency_hz: float = _f(2.0e9, POSITIVE, "carrier frequency f_c (text: 2 GHz)")
    bandwidth_hz: float = _f(0.18e6, POSITIVE, "bandwidth B_b of every transmitter")
    noise_psd_dbm_per_hz: float = _f(-174.0, Number(-250.0, 0.0), "noise power spectral density N_0")
    los_a: float = _f(1.0, POSITIVE, "environment constant a (alpha) of P_LoS")
    los_b: float = _f(1.0, POSITIVE, "environment constant b (beta) of P_LoS")
    eta_los_db: float = _f(3.0, NONNEGATIVE, "excess loss of the LoS link (mu_LoS)")
    eta_nlos_db: float = _f(23.0, NONNEGATIVE, "excess loss of the NLoS link (mu_NLoS)")
    tx_gain: float = _f(1.0, POSITIVE, "transmit antenna gain G_t (linear)")
    rx_gain: float = _f(1.0, POSITIVE, "receive antenna gain G_r (linear)")
    a2g_model: str = _f(
        "al_hourani",
        Choice(A2G_MODEL_NAMES),
        "A2G channel model (uavrl.radio.models); al_hourani: the paper's eq. 11-13",
    )
    g2g_model: str = _f(
        "two_ray",
        Choice(G2G_MODEL_NAMES),
        "two_ray: eq. 6-7 at every distance; two_ray_crossover: free space below the crossover; "
        "tr38901_uma, tr38901_umi, tr38901_rma: TR 38.901 (uavrl/radio/g2g_3gpp.py)",
    )
    rate_threshold_bps: float = _f(1000.0, POSITIVE, "rate_th: a served UE gets at least this")
    los_angle_unit: str = _f(
        "degrees",
        Choice(("degrees", "radians")),
        "unit of the elevation angle theta in eq. 11's P_LoS (Al-Hourani's a, b are for degrees)",
    )
    out_of_range_uavs: str = _f(
        "interfere",
        Choice(("interfere", "silent")),
        "interfere: every UAV interferes at every UE; silent: not beyond d_thruav of the UE",
    )
    min_distance_m: float = _f(1.0, POSITIVE, "distances are floored here (far-field guard)")
    outside_validity: str = _f(
        "error",
        Choice(("error", "extrapolate")),
        "3GPP models (tr38901_*): error: refuse heights, distances, carriers outside the standard's "
        "range; extrapolate: apply the formula beyond it",
    )
    g2g_fading: str = _f(
        "mean",
        Choice(("mean", "drawn")),
        "tr38901_* TBS-UE links: mean: LoS-probability-weighted mean loss; drawn: the layout's LoS "
        "states and spatially correlated shadowing, drawn from its seed (uavrl/radio/shadowing.py)",
    )
    a2g_shadowing: str = _f(
        "off",
        Choice(("off", "uma_av", "umi_av", "rma_av")),
        "UAV-UE link: off: the mean loss (eq. 13); uma_av, umi_av, rma_av: the layout's LoS states and "
        "spatially correlated shadowing, sigma of TR 36.777 Table B-3 (uavrl/radio/a2g_shadowing.py)",
    )
    a2g_shadowing_corr_m: float = _f(
        50.0, POSITIVE, "correlation distance of the UAV-UE LoS state and shadowing (exp(-d / d_corr))"
    )
    backhaul_model: str = _f(
        "off",
        Choice(("off", "uma_av", "umi_av", "rma_av")),
        "service condition: off; uma_av, umi_av, rma_av: a UAV whose TBS backhaul (TR 36.777 Annex B, "
        "uavrl/radio/backhaul.py) is below channel.backhaul_threshold_db serves nobody",
    )
    backhaul_threshold_db: float = _f(
        0.0, Number(-50.0, 100.0), "least backhaul SNR (SINR) a serving UAV needs"
    )
    backhaul_interference: str = _f(
        "none",
        Choice(("none", "tbs")),
        "backhaul condition: none: the SNR; tbs: the SINR, the other candidate TBSs interfering",
    )
    rma_building_height_m: float = _f(5.0, POSITIVE, "TR 38.901 RMa: average building height h (5-50)")
    rma_street_width_m: float = _f(20.0, POSITIVE, "TR 38.901 RMa: average street width W (5-50)")
    interference_range_m: float | None = _f(
        None,
        Number(0.0, low_open=True, optional=True),
        "interference cutoff: UAVs farther (horizontally) from a UE do not interfere there; "
        "backend 'spatial' only, >= uav.coverage_m; null: every UAV interferes (the paper)",
    )


@dataclass(frozen=True)
class TBSConfig:
    """Terrestrial base stations on a rows x cols grid of square cells, one TBS at each centre."""

    rows: int = _f(2, Number(1, 64, integer=True), "TBS grid rows")
    cols: int = _f(2, Number(1, 64, integer=True), "TBS grid columns")
    cell_size_m: float = _f(5200.0, POSITIVE, "side of one TBS cell")
    states: tuple[int, ...] = _f((0, 1, 1, 0), BinaryVector(), "1 working, 0 crashed, row-major")
    height_m: float = _f(100.0, POSITIVE, "TBS antenna height h_t")
    tx_power_w: float = _f(4000.0, POSITIVE, "TBS transmit power P_t")
    coverage_m: float = _f(2400.0, POSITIVE, "d_thrbs: the largest TBS-UE distance (3D)")


@dataclass(frozen=True)
class UserConfig:
    """User equipments scattered around every TBS (within its coverage) before the disaster."""

    n_users: int = _f(400, Number(1, 10_000_000, integer=True), "expected number of UEs")
    count_mode: str = _f(
        "fixed",
        Choice(("fixed", "poisson")),
        "fixed: n_users split evenly over the TBSs; poisson: a Poisson count per TBS",
    )
    height_m: float = _f(1.5, NONNEGATIVE, "UE antenna height h_m")
    on_grid: bool = _f(True, Flag(), "UEs stand on nodes of the flight grid (the paper's grid world)")


@dataclass(frozen=True)
class UAVConfig:
    """Aerial base stations: radio, the flight grid and the battery."""

    tx_power_w: float = _f(4000.0, POSITIVE, "UAV transmit power (the paper's P_t)")
    coverage_m: float = _f(1200.0, POSITIVE, "d_thruav: the largest UAV-UE distance (3D)")
    grid_cell_m: float = _f(20.0, POSITIVE, "grid step in x, y and z (the paper's 1:20 m scale)")
    altitude_min_m: float = _f(100.0, POSITIVE, "lowest flight altitude")
    altitude_max_m: float = _f(500.0, POSITIVE, "highest flight altitude")
    battery_steps: int = _f(300, Number(1, 1_000_000, integer=True), "steps per battery")
    speed_mps: float = _f(20.0, POSITIVE, "cruise speed, for the sweep's flight time")
    sweep_altitude_m: float | None = _f(
        None, Number(0.0, low_open=True, optional=True), "zigzag sweep altitude; null: lowest"
    )
    start_mode: str = _f(
        "fixed",
        Choice(("fixed", "random")),
        "fixed: one random start per deployment, every episode begins there (the paper); "
        "random: a new random start every episode",
    )
    start_seed: int = _f(0, Number(0, 2**63 - 1, integer=True), "seed of the fixed start")


@dataclass(frozen=True)
class ClusteringConfig:
    """How the discovered UEs are split among UAVs."""

    method: str = _f(
        "birch",
        Choice(("birch", "region")),
        "birch: the paper; region: no clustering (the Fig. 10 ablation)",
    )
    threshold_m: float | None = _f(
        None, Number(0.0, low_open=True, optional=True), "BIRCH radius threshold; null: coverage"
    )
    n_uavs: int | None = _f(
        None,
        Number(1, 10_000, integer=True, optional=True),
        "number of UAVs: BIRCH's final clustering to this many clusters (scikit-learn's n_clusters; "
        "the threshold is halved while too few subclusters); null: as many as the threshold gives",
    )
    branching_factor: int = _f(50, Number(2, 10_000, integer=True), "BIRCH branching factor")
    split_oversized: bool = _f(
        False, Flag(), "split clusters that no UAV position can cover whole (off in the paper)"
    )


@dataclass(frozen=True)
class WorldConfig:
    """Simulated time (docs/dynamics.md)."""

    step_duration_s: float | None = _f(
        None,
        Number(0.0, 3600.0, low_open=True, optional=True),
        "simulated time of one step; null: one grid cell at the cruise speed (20 m / 20 m/s = 1 s)",
    )


@dataclass(frozen=True)
class EnergyConfig:
    """The UAV battery in joules: rotary-wing propulsion power of Zeng, Xu and Zhang, IEEE TWC
    18(4), 2019, Table I (defaults), plus the work of climbing and a constant communication power."""

    battery_model: str = _f(
        "steps",
        Choice(("steps", "rotary_wing", "rotary_wing_accel")),
        "steps: uav.battery_steps steps, hovering included (the paper); rotary_wing: energy in joules; "
        "rotary_wing_accel: that plus the kinetic energy of every change of velocity",
    )
    battery_j: float = _f(50_000.0, POSITIVE, "usable battery energy per UAV (rotary_wing)")
    comm_power_w: float = _f(5.0, NONNEGATIVE, "power drawn by the radio payload, any motion")
    comm_power_model: str = _f(
        "constant",
        Choice(("constant", "earth_pico")),
        "constant: comm_power_w; earth_pico: 6.8 W + 4.0 x uav.tx_power_w, the EARTH model's "
        "picocell load curve (uavrl/core/powers.py), so the payload follows the transmit power",
    )
    weight_n: float = _f(20.0, POSITIVE, "aircraft weight W")
    air_density_kg_m3: float = _f(1.225, POSITIVE, "air density rho")
    rotor_radius_m: float = _f(0.4, POSITIVE, "rotor radius R")
    rotor_disc_area_m2: float = _f(0.503, POSITIVE, "rotor disc area A")
    blade_angular_velocity_rad_s: float = _f(300.0, POSITIVE, "blade angular velocity Omega")
    rotor_solidity: float = _f(0.05, Number(0.0, 1.0, low_open=True), "rotor solidity s")
    fuselage_drag_ratio: float = _f(0.6, NONNEGATIVE, "fuselage drag ratio d0")
    induced_power_correction: float = _f(0.1, NONNEGATIVE, "incremental correction factor k")
    profile_drag_coefficient: float = _f(0.012, NONNEGATIVE, "profile drag coefficient delta")
    gravity_mps2: float = _f(9.81, POSITIVE, "g, for the work of climbing m g dh = W dh")


@dataclass(frozen=True)
class MobilityConfig:
    """How the discovered unserved UEs (survivors) move during an episode."""

    user_model: str = _f(
        "static",
        Choice(("static", "random_waypoint", "group")),
        "static: the paper; random_waypoint: each UE walks to random waypoints in its TBS cell; "
        "group: survivor groups walk to shelters, rescue teams patrol between them",
    )
    speed_min_mps: float = _f(0.5, POSITIVE, "lowest walking speed (> 0: Yoon, Liu and Noble 2003)")
    speed_max_mps: float = _f(1.5, POSITIVE, "highest walking speed")
    pause_max_s: float = _f(30.0, NONNEGATIVE, "random waypoint: pause at a waypoint, uniform in [0, max]")
    n_groups: int = _f(8, Number(1, 100_000, integer=True), "group: number of groups (k-means of the UEs)")
    n_shelters: int = _f(4, Number(1, 100_000, integer=True), "group: assembly points per crashed TBS cell")
    group_radius_m: float = _f(60.0, NONNEGATIVE, "group: largest member offset change from its start")
    team_fraction: float = _f(0.25, Number(0.0, 1.0), "group: fraction of groups that are rescue teams")
    tbs_user_model: str = _f(
        "static",
        Choice(("static", "random_waypoint")),
        "static: UEs a working TBS serves stand still; random_waypoint: they walk to random "
        "waypoints within their serving TBS's coverage (so a walk never takes them out of service)",
    )


@dataclass(frozen=True)
class AftershockConfig:
    """TBS failures during an episode (docs/dynamics.md: what the system knows and does)."""

    aftershock_mode: str = _f(
        "none",
        Choice(("none", "schedule", "poisson")),
        "none: the paper; schedule: failures at given times; poisson: failures at a Poisson rate",
    )
    schedule_s: tuple[float, ...] = _f((), NumberVector(NONNEGATIVE), "schedule: failure times")
    schedule_tbs: tuple[int, ...] = _f(
        (), NumberVector(Number(0, 4095, integer=True)), "schedule: the TBS failing at each time"
    )
    rate_per_s: float = _f(0.01, POSITIVE, "poisson: failures per second (each takes a random working TBS)")
    repair_s: float = _f(
        0.0,
        NONNEGATIVE,
        "a TBS an aftershock took down works again this long after (s); 0: it never recovers",
    )
    draw: str = _f(
        "episode",
        Choice(("episode", "layout")),
        "episode: the aftershocks (times and failing TBSs) drawn from the episode's generator, so one "
        "episode seed gives the same draw on every layout; layout: from their own generator, seeded by "
        "the episode's generator, the layout's seed and the UAVs' start seed, so every layout and "
        "agent seed sees its own draw",
    )
    response: str = _f(
        "extend",
        Choice(("extend", "recluster")),
        "extend: areas kept, the failed TBS's UEs join the nearest UAV whose area grows to reach "
        "them; recluster: BIRCH into the same number of UAVs again, UAVs matched to new areas",
    )


@dataclass(frozen=True)
class Config:
    """The whole configuration of one scenario and episode."""

    channel: ChannelConfig = field(default_factory=ChannelConfig)
    tbs: TBSConfig = field(default_factory=TBSConfig)
    users: UserConfig = field(default_factory=UserConfig)
    uav: UAVConfig = field(default_factory=UAVConfig)
    clustering: ClusteringConfig = field(default_factory=ClusteringConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    mobility: MobilityConfig = field(default_factory=MobilityConfig)
    aftershock: AftershockConfig = field(default_factory=AftershockConfig)

    def __post_init__(self) -> None:
        validate(self)

    # -- conveniences ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A plain nested dict (tuples as lists) suitable for YAML or JSON."""
        return _plain(dataclasses.asdict(self))

    def with_overrides(self, overrides: Mapping[str, Any] | None = None, **leaf: Any) -> Config:
        """A copy with fields replaced.

        ``overrides`` maps dotted names (``"channel.rate_threshold_bps"``) or nested dicts
        (``{"channel": {...}}``); keyword arguments name a field by its unique leaf name
        (``rate_threshold_bps=1000``).
        """
        data = self.to_dict()
        for key, value in _flatten(overrides or {}).items():
            _set_dotted(data, key, value)
        for name, value in leaf.items():
            _set_dotted(data, leaf_path(name), value)
        return from_dict(data)


SECTIONS: dict[str, type] = {
    "channel": ChannelConfig,
    "tbs": TBSConfig,
    "users": UserConfig,
    "uav": UAVConfig,
    "clustering": ClusteringConfig,
    "world": WorldConfig,
    "energy": EnergyConfig,
    "mobility": MobilityConfig,
    "aftershock": AftershockConfig,
}


def field_docs() -> dict[str, tuple[str, str, str]]:
    """``{dotted name: (default, allowed, description)}`` for every field, for docs and --help."""
    out = {}
    for section, cls in SECTIONS.items():
        for f in fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else None
            out[f"{section}.{f.name}"] = (
                repr(default),
                f.metadata["check"].describe(),
                f.metadata["doc"],
            )
    return out


def leaf_path(name: str) -> str:
    """The dotted path of the field whose leaf name is ``name``.

    A leaf name found in more than one section (``height_m``, ``tx_power_w``, ``coverage_m``) is
    an error listing the dotted names it could mean: it is never guessed.
    """
    matches = [
        f"{section}.{name}" for section, cls in SECTIONS.items() if name in {f.name for f in fields(cls)}
    ]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise ConfigError(name, name, "a unique field name; it could mean " + " or ".join(matches))
    every = sorted({f.name for cls in SECTIONS.values() for f in fields(cls)})
    raise unknown_key_error("config", name, every)


# ----------------------------------------------------------------------------- validation
def validate(cfg: Config) -> None:
    """Check every field and the relations between fields; raise ConfigError on the first fault."""
    for section in SECTIONS:
        sub = getattr(cfg, section)
        for f in fields(sub):
            checked = f.metadata["check"].check(f"{section}.{f.name}", getattr(sub, f.name))
            object.__setattr__(sub, f.name, checked)
    tbs, uav, users = cfg.tbs, cfg.uav, cfg.users
    n_tbs = tbs.rows * tbs.cols
    if len(tbs.states) != n_tbs:
        raise ConfigError("tbs.states", list(tbs.states), f"exactly rows*cols = {n_tbs} entries of 0/1")
    if uav.altitude_max_m < uav.altitude_min_m:
        raise ConfigError(
            "uav.altitude_max_m", uav.altitude_max_m, f">= uav.altitude_min_m = {uav.altitude_min_m:g}"
        )
    if uav.altitude_min_m <= users.height_m:
        raise ConfigError("uav.altitude_min_m", uav.altitude_min_m, f"> users.height_m = {users.height_m:g}")
    if uav.altitude_max_m - users.height_m >= uav.coverage_m:
        raise ConfigError(
            "uav.altitude_max_m",
            uav.altitude_max_m,
            f"< uav.coverage_m + users.height_m = {uav.coverage_m + users.height_m:g}"
            " (a UAV must reach the ground)",
        )
    if tbs.height_m <= users.height_m:
        raise ConfigError("tbs.height_m", tbs.height_m, f"> users.height_m = {users.height_m:g}")
    if tbs.coverage_m <= tbs.height_m - users.height_m:
        raise ConfigError(
            "tbs.coverage_m",
            tbs.coverage_m,
            f"> tbs.height_m - users.height_m = {tbs.height_m - users.height_m:g}",
        )
    if uav.grid_cell_m > uav.coverage_m:
        raise ConfigError("uav.grid_cell_m", uav.grid_cell_m, f"<= uav.coverage_m = {uav.coverage_m:g}")
    if uav.sweep_altitude_m is not None and uav.sweep_altitude_m - users.height_m >= uav.coverage_m:
        raise ConfigError(
            "uav.sweep_altitude_m",
            uav.sweep_altitude_m,
            f"< uav.coverage_m + users.height_m = {uav.coverage_m + users.height_m:g}",
        )
    _validate_dynamics(cfg, n_tbs)
    cells_per_side = tbs.cell_size_m / uav.grid_cell_m
    if max(tbs.rows, tbs.cols) * cells_per_side > 200_000:
        raise ConfigError("uav.grid_cell_m", uav.grid_cell_m, "a grid of at most 200000 cells a side")


def _validate_dynamics(cfg: Config, n_tbs: int) -> None:
    mob, shock = cfg.mobility, cfg.aftershock
    if mob.speed_max_mps < mob.speed_min_mps:
        raise ConfigError(
            "mobility.speed_max_mps", mob.speed_max_mps, f">= mobility.speed_min_mps = {mob.speed_min_mps:g}"
        )
    if len(shock.schedule_tbs) != len(shock.schedule_s):
        raise ConfigError(
            "aftershock.schedule_tbs",
            list(shock.schedule_tbs),
            f"one TBS per entry of aftershock.schedule_s ({len(shock.schedule_s)} entries)",
        )
    for j in shock.schedule_tbs:
        if j >= n_tbs:
            raise ConfigError(
                "aftershock.schedule_tbs", list(shock.schedule_tbs), f"TBS indices in 0..{n_tbs - 1}"
            )


# ----------------------------------------------------------------------------- dict / YAML
def from_dict(data: Mapping[str, Any] | None) -> Config:
    """Build a Config from a nested mapping; unknown keys raise ConfigError with a did-you-mean."""
    data = dict(data or {})
    kwargs = {}
    for key, value in data.items():
        if key not in SECTIONS:
            raise unknown_key_error("config", key, SECTIONS)
        if value is None:
            continue
        if not isinstance(value, Mapping):
            raise ConfigError(key, value, "a mapping of field names to values")
        cls = SECTIONS[key]
        names = {f.name for f in fields(cls)}
        for name in value:
            if name not in names:
                raise unknown_key_error(key, name, names)
        kwargs[key] = cls(**dict(value))
    return Config(**kwargs)


def load_yaml(path: str | Path) -> Config:
    """Read a Config from a YAML file (a mapping of sections, optionally with ``preset:``)."""
    data = read_yaml_mapping(path, "config file")
    preset_name = data.pop("preset", None)
    base = preset(preset_name) if preset_name is not None else Config()
    return base.with_overrides(data)


def read_yaml_mapping(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a YAML file that must hold a mapping; errors name the file and the line.

    The file must be UTF-8 and may not repeat a key or expand aliases beyond a small bound (see
    :mod:`uavrl.core.safe_yaml`).
    """
    return read_mapping(path, what)


def save_yaml(cfg: Config, path: str | Path) -> None:
    """Write the full resolved config as YAML (atomically)."""
    atomic_write_text(path, yaml.safe_dump(cfg.to_dict(), sort_keys=False))


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    if len(parts) != 2:
        raise ConfigError(dotted, value, "a field named section.field (e.g. channel.los_a)")
    section, name = parts
    if section not in SECTIONS:
        raise unknown_key_error("config", section, SECTIONS)
    names = {f.name for f in fields(SECTIONS[section])}
    if name not in names:
        raise unknown_key_error(section, name, names)
    data[section][name] = list(value) if isinstance(value, tuple) else value


# ----------------------------------------------------------------------------- presets
def _al_hourani(a: float, b: float, eta_los: float, eta_nlos: float) -> Config:
    return Config(channel=ChannelConfig(los_a=a, los_b=b, eta_los_db=eta_los, eta_nlos_db=eta_nlos))


def _realistic_power(base: Config | None = None) -> Config:
    return (base or Config()).with_overrides(realistic_power_overrides())


PRESETS: dict[str, Config] = {
    "paper": Config(),
    "realistic-power": _realistic_power(),
    "suburban": _al_hourani(4.88, 0.43, 0.1, 21.0),
    "urban": _al_hourani(9.61, 0.16, 1.0, 20.0),
    "dense-urban": _al_hourani(12.08, 0.11, 1.6, 23.0),
    "highrise-urban": _al_hourani(27.23, 0.08, 2.3, 34.0),
    # Al-Hourani's excess losses with the sigmoid fitted to the LoS of a procedural P.1410 city of
    # each environment (a street-level UE; `uavrl city-los --links 100000 --seed 1`, uavrl/radio/city.py)
    "city-suburban": _al_hourani(1.33, 0.058, 0.1, 21.0),
    "city-urban": _al_hourani(6.44, 0.062, 1.0, 20.0),
    "city-dense-urban": _al_hourani(11.89, 0.065, 1.6, 23.0),
    "city-highrise-urban": _al_hourani(26.26, 0.077, 2.3, 34.0),
    # TR 38.901 UMa TBSs (25 m, 2 km cells, serving within 1 km, so every TBS-UE link is inside
    # UMa's 5 km) at 46 dBm, UAVs at 30 dBm over Al-Hourani's urban channel (uavrl/radio/)
    "urban-3gpp": _realistic_power(_al_hourani(9.61, 0.16, 1.0, 20.0)).with_overrides(
        {
            "channel.g2g_model": "tr38901_uma",
            "tbs.height_m": 25.0,
            "tbs.cell_size_m": 2000.0,
            "tbs.coverage_m": 1000.0,
        }
    ),
}


def preset(name: str) -> Config:
    """The named preset (``paper``, ``suburban``, ``urban``, ``dense-urban``, ``highrise-urban``)."""
    if name not in PRESETS:
        raise ConfigError("preset", name, "one of: " + ", ".join(PRESETS) + did_you_mean(str(name), PRESETS))
    return PRESETS[name]


def resolve(
    preset_name: str = "paper",
    overrides: Mapping[str, Any] | None = None,
    config: Config | Mapping[str, Any] | None = None,
) -> Config:
    """A preset (or an explicit ``config``) with ``overrides`` applied."""
    if isinstance(config, Config):
        base = config
    elif config is not None:
        base = preset(preset_name).with_overrides(config)
    else:
        base = preset(preset_name)
    return base.with_overrides(overrides or {})


__all__ = [
    "ChannelConfig",
    "AftershockConfig",
    "Choice",
    "Flag",
    "ListOf",
    "Number",
    "check_fields",
    "ClusteringConfig",
    "Config",
    "EnergyConfig",
    "MobilityConfig",
    "PRESETS",
    "TBSConfig",
    "UAVConfig",
    "UserConfig",
    "WorldConfig",
    "field_docs",
    "from_dict",
    "leaf_path",
    "load_yaml",
    "preset",
    "resolve",
    "save_yaml",
    "validate",
]
