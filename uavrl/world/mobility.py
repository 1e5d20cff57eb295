"""User mobility: the discovered survivors walk during an episode (positions in m, time in s).

Two models, both vectorised over the UEs and driven by the simulator's own generator:

- **Random waypoint** (Johnson and Maltz, "Dynamic Source Routing in Ad Hoc Wireless Networks",
  1996; as defined in Camp, Boleng and Davies, "A survey of mobility models for ad hoc network
  research", WCMC 2(5), 2002): each UE walks in a straight line to a waypoint drawn uniformly in
  its TBS cell, at a speed drawn uniformly in [speed_min, speed_max], pauses a time uniform in
  [0, pause_max], and draws the next waypoint. The lowest speed is kept above zero because with
  v_min = 0 the mean speed decays towards zero (Yoon, Liu and Noble, "Random waypoint considered
  harmful", INFOCOM 2003). Defaults 0.5-1.5 m/s bracket measured pedestrian walking speeds
  (mean 1.2-1.4 m/s, slower for older pedestrians: Knoblauch, Pietrucha and Nitzburg, "Field
  studies of pedestrian walking speed and start-up time", Transp. Res. Rec. 1538, 1996); the
  30 s pause is a configured choice, not from a source.
- **Group** (reference point group mobility, Hong, Gerla, Pei and Chiang, MSWiM 1999): the UEs
  are split into groups by k-means on their positions; each group's reference point walks to an
  assembly point (a shelter, ``n_shelters`` drawn uniformly in every crashed TBS cell) at a group
  speed; survivor groups go to their nearest shelter and stay; rescue teams (``team_fraction`` of
  the groups) patrol from shelter to shelter, pausing at each. A member is its reference point plus
  an offset that wanders (a bounded random walk) at most ``group_radius_m`` from where it began,
  held in its TBS cell.

A step advances the clock by ``dt`` seconds; a UE covers at most speed_max * dt in it (at most one
waypoint is reached per step; time left after reaching it counts towards the pause). Positions
stay in the TBS cell where each UE began (so in the world rectangle). In the grid world
(``users.on_grid``) the network sees each UE on its nearest grid node (:func:`network_xy_m`), as
the paper places UEs on nodes; the walk itself is continuous.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config, MobilityConfig
from uavrl.world.kmeans import kmeans_labels


def cell_bounds_m(config: Config, xy_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M, 4) x0, y0, x1, y1 of the TBS cell holding each point (m)."""
    t = config.tbs
    col = np.clip(np.floor(xy_m[:, 0] / t.cell_size_m), 0, t.cols - 1)
    row = np.clip(np.floor(xy_m[:, 1] / t.cell_size_m), 0, t.rows - 1)
    x0, y0 = col * t.cell_size_m, row * t.cell_size_m
    return np.stack([x0, y0, x0 + t.cell_size_m, y0 + t.cell_size_m], axis=1)


def network_xy_m(xy_m: NDArray[np.float64], cell_m: float | None) -> NDArray[np.float64]:
    """Where the network sees the UEs: the nearest grid node when ``cell_m`` is given (m)."""
    if cell_m is None:
        return xy_m.copy()
    return np.round(xy_m / cell_m) * cell_m


def _uniform_in(bounds: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    u = rng.random((len(bounds), 2))
    return bounds[:, :2] + u * (bounds[:, 2:] - bounds[:, :2])


def _uniform_in_region(
    bounds: NDArray[np.float64], disc: NDArray[np.float64] | None, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Points uniform in each rectangle (x0, y0, x1, y1), or in its intersection with the disc
    (cx, cy, r) where ``disc`` is given (rejection sampling; the rectangle where the disc holds
    too little of it to sample, its clipped centre)."""
    out = _uniform_in(bounds, rng)
    if disc is None:
        return out
    todo = np.hypot(*(out - disc[:, :2]).T) > disc[:, 2]
    for _ in range(64):
        if not todo.any():
            return out
        out[todo] = _uniform_in(bounds[todo], rng)
        todo[todo] = np.hypot(*(out[todo] - disc[todo, :2]).T) > disc[todo, 2]
    out[todo] = np.clip(disc[todo, :2], bounds[todo, :2], bounds[todo, 2:])
    return out


def _walk(
    xy: NDArray[np.float64], dest: NDArray[np.float64], dist_m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Move each point up to ``dist_m`` towards ``dest``: new points, arrived, distance left over."""
    gap = dest - xy
    length = np.hypot(gap[:, 0], gap[:, 1])
    arrived = length <= dist_m
    frac = np.where(arrived, 1.0, dist_m / np.maximum(length, 1e-300))
    new = np.where(arrived[:, None], dest, xy + gap * frac[:, None])
    return new, arrived, np.where(arrived, dist_m - length, 0.0)


@dataclass
class RandomWaypoint:
    """Random-waypoint walkers, each inside its own rectangle (and disc, where given).

    The region (rectangle, or rectangle and disc) is convex and every waypoint is drawn in it, so
    a walker that starts inside never leaves it.

    Attributes:
        xy_m: (M, 2) positions.
        bounds_m: (M, 4) x0, y0, x1, y1 of each UE's region.
        disc_m: (M, 3) cx, cy, r of a disc each UE also stays in, or None.
        dest_m: (M, 2) current waypoints.
        speed_mps: (M,) current leg's speed.
        pause_s: (M,) pause left before the current leg starts.
    """

    cfg: MobilityConfig
    xy_m: NDArray[np.float64]
    bounds_m: NDArray[np.float64]
    disc_m: NDArray[np.float64] | None = None
    dest_m: NDArray[np.float64] = field(init=False)
    speed_mps: NDArray[np.float64] = field(init=False)
    pause_s: NDArray[np.float64] = field(init=False)

    def start(self, rng: np.random.Generator) -> None:
        """Draw the first legs (every UE starts walking)."""
        self.xy_m = np.array(self.xy_m, dtype=float)
        m = len(self.xy_m)
        self.dest_m = _uniform_in_region(self.bounds_m, self.disc_m, rng)
        self.speed_mps = rng.uniform(self.cfg.speed_min_mps, self.cfg.speed_max_mps, m)
        self.pause_s = np.zeros(m)

    def step(self, dt_s: float, rng: np.random.Generator) -> NDArray[np.float64]:
        """Advance ``dt_s`` seconds; returns the new positions (M, 2) (m)."""
        pausing = np.minimum(self.pause_s, dt_s)
        self.pause_s -= pausing
        self.xy_m, arrived, left_m = _walk(self.xy_m, self.dest_m, self.speed_mps * (dt_s - pausing))
        k = int(arrived.sum())
        if k:
            left_s = left_m[arrived] / self.speed_mps[arrived]
            self.pause_s[arrived] = np.maximum(rng.uniform(0.0, self.cfg.pause_max_s, k) - left_s, 0.0)
            disc = None if self.disc_m is None else self.disc_m[arrived]
            self.dest_m[arrived] = _uniform_in_region(self.bounds_m[arrived], disc, rng)
            self.speed_mps[arrived] = rng.uniform(self.cfg.speed_min_mps, self.cfg.speed_max_mps, k)
        return self.xy_m

    def add(
        self,
        xy_m: NDArray[np.float64],
        bounds_m: NDArray[np.float64],
        rng: np.random.Generator,
        disc_m: NDArray[np.float64] | None = None,
    ) -> None:
        """New walkers (UEs that became targets mid-episode) at ``xy_m`` (K, 2; m), walking at once
        within ``bounds_m`` (m).

        ``disc_m``: (K, 3) their discs (centre x, y and radius, m), required (and only allowed) when
        the walkers have discs.
        """
        k = len(xy_m)
        if (disc_m is None) != (self.disc_m is None):
            raise ValueError("discs for every walker or for none")
        self.xy_m = np.vstack([self.xy_m, xy_m])
        self.bounds_m = np.vstack([self.bounds_m, bounds_m])
        if disc_m is not None and self.disc_m is not None:
            self.disc_m = np.vstack([self.disc_m, disc_m])
        self.dest_m = np.vstack([self.dest_m, _uniform_in_region(bounds_m, disc_m, rng)])
        self.speed_mps = np.concatenate(
            [self.speed_mps, rng.uniform(self.cfg.speed_min_mps, self.cfg.speed_max_mps, k)]
        )
        self.pause_s = np.concatenate([self.pause_s, np.zeros(k)])

    def keep(self, mask: NDArray[np.bool_]) -> None:
        """Keep only the walkers where ``mask`` is True (the others stop being walkers here)."""
        self.xy_m, self.bounds_m = self.xy_m[mask], self.bounds_m[mask]
        if self.disc_m is not None:
            self.disc_m = self.disc_m[mask]
        self.dest_m, self.speed_mps = self.dest_m[mask], self.speed_mps[mask]
        self.pause_s = self.pause_s[mask]


@dataclass
class GroupMobility:
    """Groups whose reference points walk to shelters; members keep a wandering offset.

    Attributes:
        xy_m: (M, 2) member positions.
        group: (M,) group of each member.
        ref_m: (G, 2) reference points.
        shelters_m: (S, 2) assembly points.
        goal: (G,) shelter each group is heading for.
        team: (G,) True for rescue teams (they patrol), False for survivor groups (they stay).
        speed_mps: (G,) group speeds.
        pause_s: (G,) pause left at a shelter (teams).
        offset_m: (M, 2) member offsets from their reference point; offset0_m where they began.
        bounds_m: (M, 4) the TBS cell each member stays in (x0, y0, x1, y1).
    """

    cfg: MobilityConfig
    xy_m: NDArray[np.float64]
    group: NDArray[np.int64]
    shelters_m: NDArray[np.float64]
    team: NDArray[np.bool_]
    bounds_m: NDArray[np.float64]
    ref_m: NDArray[np.float64] = field(init=False)
    goal: NDArray[np.int64] = field(init=False)
    speed_mps: NDArray[np.float64] = field(init=False)
    pause_s: NDArray[np.float64] = field(init=False)
    offset_m: NDArray[np.float64] = field(init=False)
    offset0_m: NDArray[np.float64] = field(init=False)

    def start(self, rng: np.random.Generator) -> None:
        """Reference points at the group centroids; survivors head for their nearest shelter."""
        self.xy_m = np.array(self.xy_m, dtype=float)
        g = len(self.team)
        counts = np.bincount(self.group, minlength=g).astype(float)
        ref = np.stack([np.bincount(self.group, self.xy_m[:, k], minlength=g) for k in (0, 1)], axis=1)
        self.ref_m = ref / np.maximum(counts, 1.0)[:, None]
        d = np.hypot(*(self.ref_m[:, None, :] - self.shelters_m[None, :, :]).transpose(2, 0, 1))
        nearest = np.argmin(d, axis=1)
        self.goal = np.where(self.team, rng.integers(len(self.shelters_m), size=g), nearest)
        self.speed_mps = rng.uniform(self.cfg.speed_min_mps, self.cfg.speed_max_mps, g)
        self.pause_s = np.zeros(g)
        self.offset_m = self.xy_m - self.ref_m[self.group]
        self.offset0_m = self.offset_m.copy()

    def step(self, dt_s: float, rng: np.random.Generator) -> NDArray[np.float64]:
        """Advance ``dt_s`` seconds; returns the new member positions (M, 2) (m)."""
        pausing = np.minimum(self.pause_s, dt_s)
        self.pause_s -= pausing
        self.ref_m, arrived, _ = _walk(
            self.ref_m, self.shelters_m[self.goal], self.speed_mps * (dt_s - pausing)
        )
        relaunch = arrived & self.team
        k = int(relaunch.sum())
        if k:  # teams pause, then head for another shelter
            self.pause_s[relaunch] = rng.uniform(0.0, self.cfg.pause_max_s, k)
            self.goal[relaunch] = rng.integers(len(self.shelters_m), size=k)
        # members wander around their start offset (a bounded random walk at the lowest speed)
        m = len(self.xy_m)
        phi = rng.uniform(0.0, 2.0 * np.pi, m)
        r = self.cfg.speed_min_mps * dt_s * rng.random(m)
        offset = self.offset_m + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
        drift = offset - self.offset0_m
        norm = np.hypot(drift[:, 0], drift[:, 1])
        limit = self.cfg.group_radius_m
        offset = np.where(
            (norm > limit)[:, None],
            self.offset0_m + drift * (limit / np.maximum(norm, 1e-300))[:, None],
            offset,
        )
        target = self.ref_m[self.group] + offset
        target = np.clip(target, self.bounds_m[:, :2], self.bounds_m[:, 2:])
        # no member outruns the fastest pedestrian
        move = target - self.xy_m
        length = np.hypot(move[:, 0], move[:, 1])
        cap = self.cfg.speed_max_mps * dt_s
        scale = np.where(length > cap, cap / np.maximum(length, 1e-300), 1.0)
        self.xy_m = self.xy_m + move * scale[:, None]
        self.offset_m = self.xy_m - self.ref_m[self.group]
        return self.xy_m

    def add(self, xy_m: NDArray[np.float64], bounds_m: NDArray[np.float64], rng: np.random.Generator) -> None:
        """New members (UEs that became targets mid-episode) at ``xy_m`` (K, 2; m): each joins the
        nearest group."""
        d = np.hypot(*(xy_m[:, None, :] - self.ref_m[None, :, :]).transpose(2, 0, 1))
        group = np.argmin(d, axis=1).astype(np.int64)
        offset = xy_m - self.ref_m[group]
        self.xy_m = np.vstack([self.xy_m, xy_m])
        self.group = np.concatenate([self.group, group])
        self.bounds_m = np.vstack([self.bounds_m, bounds_m])
        self.offset_m = np.vstack([self.offset_m, offset])
        self.offset0_m = np.vstack([self.offset0_m, offset])

    def keep(self, mask: NDArray[np.bool_]) -> None:
        """Keep only the members where ``mask`` is True (groups stay, perhaps empty)."""
        self.xy_m, self.group, self.bounds_m = self.xy_m[mask], self.group[mask], self.bounds_m[mask]
        self.offset_m, self.offset0_m = self.offset_m[mask], self.offset0_m[mask]


def shelters_m(
    config: Config, crashed_tbs: NDArray[np.int64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """(S, 2) ``n_shelters`` assembly points drawn uniformly in each crashed TBS's cell (m)."""
    t = config.tbs
    n = config.mobility.n_shelters
    rows, cols = np.divmod(np.asarray(crashed_tbs, dtype=np.int64), t.cols)
    x0 = np.repeat(cols * t.cell_size_m, n)
    y0 = np.repeat(rows * t.cell_size_m, n)
    u = rng.random((len(x0), 2))
    return np.stack([x0 + u[:, 0] * t.cell_size_m, y0 + u[:, 1] * t.cell_size_m], axis=1)


def make_mobility(
    config: Config,
    xy_m: NDArray[np.float64],
    crashed_tbs: NDArray[np.int64],
    rng: np.random.Generator,
) -> RandomWaypoint | GroupMobility | None:
    """The configured mobility model over the UEs at ``xy_m`` (M, 2; m), started (``None`` when static)."""
    cfg = config.mobility
    xy_m = np.asarray(xy_m, dtype=float)
    if cfg.user_model == "static" or len(xy_m) == 0:
        return None
    if cfg.user_model == "random_waypoint":
        model: RandomWaypoint | GroupMobility = RandomWaypoint(cfg, xy_m, cell_bounds_m(config, xy_m))
    else:
        g = min(cfg.n_groups, len(xy_m))
        labels = kmeans_labels(xy_m, g, int(rng.integers(2**31 - 1)))
        team = np.zeros(g, dtype=bool)
        team[rng.permutation(g)[: int(round(cfg.team_fraction * g))]] = True
        model = GroupMobility(
            cfg,
            xy_m,
            labels.astype(np.int64),
            shelters_m(config, crashed_tbs, rng),
            team,
            cell_bounds_m(config, xy_m),
        )
    model.start(rng)
    return model
