"""The post-disaster scenario: TBS layout and states, UEs around the TBSs, who is unserved (cs_m).

The world is a rows x cols grid of square TBS cells (the paper: 2 x 2 cells of 5200 m) with one
TBS at each cell centre; TBS j is at row j // cols, column j % cols (row-major, rows going up in
y). Before the disaster every UE was served, so the UEs of TBS j lie inside its coverage: a
uniform point process in the disc whose 3D distance to the antenna is at most d_thrbs (a PPP
conditioned on its count); in the paper's grid world (``users.on_grid``) each UE then stands on
the nearest node of the 20 m flight grid. After the disaster a UE has cs_m = 1 when a working TBS lies within
d_thrbs of it (eq. 1, 5), else cs_m = 0.

A scenario is fixed by its config and seed, and can be saved to (and loaded from) a ``.npz`` file
so that it can be shared.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config, from_dict
from uavrl.core.errors import ConfigError, FileError, ScenarioFileError, short_repr
from uavrl.core.guard import check_unsealed
from uavrl.core.io import atomic_write_bytes
from uavrl.core.loaders import read_npz

SCENARIO_FORMAT = "uavrl-scenario-1"


@dataclass(frozen=True)
class Scenario:
    """TBSs and UEs of one post-disaster scenario (positions in metres).

    Attributes:
        config: the configuration it was built from.
        seed: the seed of its UE point process (``None`` when loaded from a file without one).
        tbs_xy_m: (J, 2) TBS positions.
        tbs_working: (J,) True for a working TBS.
        users_xy_m: (M, 2) UE positions.
        user_home_tbs: (M,) the TBS each UE was placed around.
    """

    config: Config
    seed: int | None
    tbs_xy_m: NDArray[np.float64]
    tbs_working: NDArray[np.bool_]
    users_xy_m: NDArray[np.float64]
    user_home_tbs: NDArray[np.int64]

    # -- derived ----------------------------------------------------------------------------
    @property
    def n_users(self) -> int:
        return len(self.users_xy_m)

    @property
    def n_tbs(self) -> int:
        return len(self.tbs_xy_m)

    @property
    def world_size_m(self) -> tuple[float, float]:
        """(width, height) of the world (m)."""
        t = self.config.tbs
        return t.cols * t.cell_size_m, t.rows * t.cell_size_m

    def tbs_distance_m(self) -> NDArray[np.float64]:
        """(J, M) 3D TBS-UE distances, eq. (4) with z_b = h_t - h_m (m)."""
        dh = self.config.tbs.height_m - self.config.users.height_m
        dxy = self.users_xy_m[None, :, :] - self.tbs_xy_m[:, None, :]
        return np.sqrt((dxy**2).sum(-1) + dh * dh)

    def serving_tbs(self) -> NDArray[np.int64]:
        """(M,) the nearest working TBS within d_thrbs of each UE (eq. 5-6), -1 where none."""
        d = self.tbs_distance_m()
        d = np.where(self.tbs_working[:, None] & (d <= self.config.tbs.coverage_m), d, np.inf)
        nearest = np.argmin(d, axis=0)
        return np.where(np.isfinite(d[nearest, np.arange(self.n_users)]), nearest, -1)

    def connection_state(self) -> NDArray[np.int8]:
        """(M,) cs_m of eq. (1): 1 when a working TBS serves the UE, 0 when it needs a UAV."""
        return (self.serving_tbs() >= 0).astype(np.int8)

    def tbs_cell_bounds_m(self, j: int) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of TBS j's cell."""
        t = self.config.tbs
        r, c = divmod(j, t.cols)
        return c * t.cell_size_m, r * t.cell_size_m, (c + 1) * t.cell_size_m, (r + 1) * t.cell_size_m

    # -- file --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the scenario to ``path`` (``.npz``) atomically."""
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            format=np.array(SCENARIO_FORMAT),
            config_json=np.array(json.dumps(self.config.to_dict())),
            seed=np.array(-1 if self.seed is None else self.seed, dtype=np.int64),
            tbs_xy_m=self.tbs_xy_m,
            tbs_working=self.tbs_working,
            users_xy_m=self.users_xy_m,
            user_home_tbs=self.user_home_tbs,
        )
        atomic_write_bytes(path, buf.getvalue())


def tbs_positions_m(config: Config) -> NDArray[np.float64]:
    """(J, 2) TBS positions at the centres of a rows x cols grid of cells (row-major)."""
    t = config.tbs
    rows, cols = np.divmod(np.arange(t.rows * t.cols), t.cols)
    return np.stack([(cols + 0.5) * t.cell_size_m, (rows + 0.5) * t.cell_size_m], axis=1)


def user_disc_radius_m(config: Config) -> float:
    """Horizontal radius of a TBS's coverage at UE height: sqrt(d_thrbs^2 - (h_t - h_m)^2) (m)."""
    dh = config.tbs.height_m - config.users.height_m
    return float(np.sqrt(config.tbs.coverage_m**2 - dh * dh))


def users_per_tbs(config: Config, rng: np.random.Generator) -> NDArray[np.int64]:
    """How many UEs each TBS had: ``n_users`` split evenly, or a Poisson count per TBS."""
    n_tbs = config.tbs.rows * config.tbs.cols
    n = config.users.n_users
    if config.users.count_mode == "poisson":
        return rng.poisson(n / n_tbs, size=n_tbs).astype(np.int64)
    counts = np.full(n_tbs, n // n_tbs, dtype=np.int64)
    counts[: n % n_tbs] += 1
    return counts


def sample_users_in_disc(
    rng: np.random.Generator,
    centre_xy_m: NDArray[np.float64],
    radius_m: float,
    count: int,
    world_size_m: tuple[float, float],
    grid_cell_m: float | None = None,
) -> NDArray[np.float64]:
    """``count`` points (m) uniform in the disc of ``radius_m`` (m) around ``centre_xy_m`` (m),
    inside the world rectangle (``world_size_m``, m).

    With ``grid_cell_m`` every point is moved to its nearest grid node (multiples of the cell);
    points whose node leaves the disc or the world are drawn again.
    """
    out = np.empty((0, 2))
    while len(out) < count:
        need = count - len(out)
        r = radius_m * np.sqrt(rng.random(need))
        phi = 2.0 * np.pi * rng.random(need)
        pts = centre_xy_m + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
        if grid_cell_m is not None:
            pts = np.round(pts / grid_cell_m) * grid_cell_m
        keep = (
            (pts[:, 0] >= 0)
            & (pts[:, 0] <= world_size_m[0])
            & (pts[:, 1] >= 0)
            & (pts[:, 1] <= world_size_m[1])
            & (np.hypot(*(pts - centre_xy_m).T) <= radius_m)
        )
        out = np.concatenate([out, pts[keep]])
    return out


def make_scenario(config: Config, seed: int) -> Scenario:
    """Place TBSs and UEs for ``config``; the UE point process is seeded by ``seed`` alone."""
    check_unsealed("make_scenario")  # not for a learning-track agent's code (uavrl.core.guard)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError("seed", seed, "an integer >= 0")
    rng = np.random.default_rng(int(seed))
    tbs_xy = tbs_positions_m(config)
    world = (config.tbs.cols * config.tbs.cell_size_m, config.tbs.rows * config.tbs.cell_size_m)
    radius = user_disc_radius_m(config)
    counts = users_per_tbs(config, rng)
    cell = config.uav.grid_cell_m if config.users.on_grid else None
    users = [sample_users_in_disc(rng, tbs_xy[j], radius, int(k), world, cell) for j, k in enumerate(counts)]
    home = np.repeat(np.arange(len(counts)), counts)
    return Scenario(
        config=config,
        seed=int(seed),
        tbs_xy_m=tbs_xy,
        tbs_working=np.asarray(config.tbs.states, dtype=bool),
        users_xy_m=np.concatenate(users) if users else np.empty((0, 2)),
        user_home_tbs=home.astype(np.int64),
    )


_REQUIRED = ("format", "config_json", "seed", "tbs_xy_m", "tbs_working", "users_xy_m", "user_home_tbs")


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario written by :meth:`Scenario.save`; every array is checked."""
    path = Path(path)
    try:
        data = read_npz(path, "scenario file")
    except FileError as exc:
        raise ScenarioFileError(f"{exc}; the file should be written by 'uavrl scenario --save'") from None
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise ScenarioFileError(
            f"scenario file {path}: missing arrays {missing}; allowed: a file written by "
            "'uavrl scenario --save'"
        )
    arrays = {k: data[k] for k in _REQUIRED}
    for key in ("format", "config_json"):
        if arrays[key].shape != () or arrays[key].dtype.kind != "U":
            raise ScenarioFileError(
                f"scenario file {path}: {key} is a {arrays[key].dtype} array of shape "
                f"{arrays[key].shape}; allowed: one string"
            )
    if str(arrays["format"]) != SCENARIO_FORMAT:
        raise ScenarioFileError(
            f"scenario file {path}: format = {short_repr(str(arrays['format']), 60)}; "
            f"allowed: {SCENARIO_FORMAT!r}"
        )
    if arrays["seed"].shape != () or arrays["seed"].dtype.kind not in "iu":
        raise ScenarioFileError(
            f"scenario file {path}: seed is a {arrays['seed'].dtype} array of shape "
            f"{arrays['seed'].shape}; allowed: one integer"
        )
    try:
        config_data = json.loads(str(arrays["config_json"]))
    except (json.JSONDecodeError, RecursionError):
        raise ScenarioFileError(f"scenario file {path}: config_json is not valid JSON") from None
    if not isinstance(config_data, dict):
        raise ScenarioFileError(f"scenario file {path}: config_json is not a JSON mapping of sections")
    try:
        config = from_dict(config_data)
    except ConfigError as exc:
        raise ScenarioFileError(f"scenario file {path}: config_json: {exc}") from None
    n_tbs = config.tbs.rows * config.tbs.cols
    _check_array(path, "tbs_xy_m", arrays["tbs_xy_m"], (n_tbs, 2), np.floating)
    _check_array(path, "tbs_working", arrays["tbs_working"], (n_tbs,), np.bool_)
    users = arrays["users_xy_m"]
    _check_array(path, "users_xy_m", users, (None, 2), np.floating)
    _check_array(path, "user_home_tbs", arrays["user_home_tbs"], (len(users),), np.integer)
    home = arrays["user_home_tbs"]
    if len(home) and (home.min() < 0 or home.max() >= n_tbs):
        raise ScenarioFileError(f"scenario file {path}: user_home_tbs has values outside 0..{n_tbs - 1}")
    if not np.array_equal(arrays["tbs_working"], np.asarray(config.tbs.states, dtype=bool)):
        raise ScenarioFileError(f"scenario file {path}: tbs_working disagrees with tbs.states")
    seed = int(arrays["seed"])
    return Scenario(
        config=config,
        seed=None if seed < 0 else seed,
        tbs_xy_m=arrays["tbs_xy_m"].astype(float),
        tbs_working=arrays["tbs_working"].astype(bool),
        users_xy_m=users.astype(float),
        user_home_tbs=home.astype(np.int64),
    )


def _check_array(path: Path, name: str, arr: np.ndarray, shape: tuple, kind: type) -> None:
    want = "(" + ", ".join("M" if s is None else str(s) for s in shape) + ")"
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ScenarioFileError(f"scenario file {path}: {name} has shape {arr.shape}; allowed: {want}")
    if not np.issubdtype(arr.dtype, kind):
        raise ScenarioFileError(
            f"scenario file {path}: {name} has dtype {arr.dtype}; allowed: {kind.__name__}"
        )
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise ScenarioFileError(f"scenario file {path}: {name} holds NaN or infinity; allowed: finite")
