"""Named, versioned, frozen benchmark tasks.

A task fixes everything a score depends on: the config (a preset and overrides), the UE layouts
an agent may train and tune on, a disjoint set of held-out evaluation layouts, the start mode,
the training budget and the evaluation protocol. ``paper-v1`` is task ``paper``, version 1;
changing any field of a task makes a new version (a new entry here; old ones stay, so old scores
stay comparable). :meth:`TaskSpec.spec_hash` hashes every field and the resolved config, so a
run's metadata says exactly which task it ran (a changed preset default changes the hash too).

Two protocols:

- ``per-layout`` (the paper's setting): one deployment, learned online. A scored run trains from
  scratch on one held-out layout with the task's budget and is evaluated there: the score is the
  learning algorithm's, on deployments it was never tuned on. The training layouts are the only
  ones used for development and tuning (``uavrl train --task``, ``gym.make``, tuning).
- ``per-episode`` (``generalize``): a new layout every episode, drawn from the training pool;
  a scored run is evaluated on the held-out layouts, never trained on. Only policies that read
  the layout through their observation can do well; agents whose tables are tied to one
  deployment (tabular) cannot run it.

Layout ``k`` is the UE point process of :func:`uavrl.world.scenario.make_scenario` with seed ``k``.
Training layouts are seeds below 1000, evaluation layouts seeds from 1000 on.

Why these tasks (numbers from ``uavrl leaderboard``'s planner and the sensitivity table in
``docs/leaderboard.md``):

- at the paper's rate threshold (1 kbit/s) the threshold never binds: the reward is the count of
  a cluster's UEs within 1200 m, and with a = b = 1 the lowest altitude is always best, so the
  altitude is idle there (``paper-1level`` is the same task with one altitude level);
- the ``*-voice`` family takes the rate threshold from a real service: 4.75 kbit/s, the lowest
  codec mode of AMR (3GPP TS 26.071), the codec of GSM/UMTS voice calls and of VoLTE's
  fallback; below it a UE cannot hold a voice call, the first service needed after a disaster.
  At 4.75 kbit/s (a UAV's 180 kHz shared by ~25-40 UEs of its cluster) the SINR decides who is
  served, so interference, LoS/NLoS and the altitude matter.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavrl.core.config import Config, preset
from uavrl.core.errors import ConfigError, did_you_mean
from uavrl.engine.simulator import Simulator
from uavrl.tasks.dynamic import (
    DYNAMIC_TASKS,
    V2,
    V2_DESCRIPTIONS,
    V2_LAYOUTS,
    V3,
    V3_DESCRIPTIONS,
    V4,
    V4_DESCRIPTIONS,
    dynamic_overrides,
)
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.world.scenario import make_scenario

VOICE_RATE_BPS = 4750.0
"""The lowest AMR codec mode (3GPP TS 26.071): the least a voice call needs (bit/s)."""
FULL_RATE_VOICE_BPS = 12200.0
"""The highest AMR-NB codec mode, 12.2 kbit/s (3GPP TS 26.071; GSM's enhanced full rate) (bit/s)."""

PROTOCOLS = ("per-layout", "per-episode")
TRACKS = ("standard", "paper")
"""Where a task is ranked. ``standard``: on the standard track (:func:`standard_split`: training on
a pool of layouts, a new one every episode; evaluation on >= 10 held-out layouts of the same UAV
count, >= 3 agent seeds, >= 30 runs per cell), its per-layout protocol still run as the paper's
track. ``paper``: on the paper's track only (the per-layout protocol): a task that is saturated or
has too little headroom to rank on (``uavrl headroom``, docs/headroom.md)."""
UNHASHED = ("track",)
"""Fields left out of :meth:`TaskSpec.spec_hash`: where a task is ranked is not what it is, so a
task moved between tracks keeps its hash and its scores stay comparable."""
HASH_NEUTRAL: Mapping[str, Any] = {
    "channel.a2g_shadowing": "off",
    "channel.a2g_shadowing_corr_m": 50.0,
    "channel.backhaul_model": "off",
    "channel.backhaul_threshold_db": 0.0,
    "channel.backhaul_interference": "none",
    "channel.g2g_fading": "mean",
    "channel.outside_validity": "error",
    "channel.rma_building_height_m": 5.0,
    "channel.rma_street_width_m": 20.0,
    "energy.comm_power_model": "constant",
    "aftershock.draw": "episode",
}
"""Config fields (``section.field``) added after the v1 tasks were published, with the value at
which the code behaves exactly as before they existed. :meth:`TaskSpec.spec_hash` leaves such a
field out while it holds that value, so every published task keeps its published hash; a new
field enters this table only with the value that reproduces the old behaviour."""


def _hashed_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` (a nested dict, section -> field -> value) without its hash-neutral fields."""
    out: dict[str, Any] = {}
    for section, values in config.items():
        if not isinstance(values, Mapping):
            out[section] = values
            continue
        kept = {
            key: value
            for key, value in values.items()
            if not (f"{section}.{key}" in HASH_NEUTRAL and HASH_NEUTRAL[f"{section}.{key}"] == value)
        }
        out[section] = kept
    return out


METRICS = ("coverage_final", "coverage_best", "service_time")
"""Per-run scores: the fraction of the discovered UEs served at the end (``coverage_final``) or at
best (``coverage_best``) of a greedy evaluation episode; ``service_time``: the mean over the UAVs
and over the whole horizon (``uav.battery_steps`` steps) of M_n / M_total_n (capped at 1), 0
after an episode that ends early (for tasks whose battery or world can end an episode)."""
START_MODES = ("fixed", "random")


@dataclass(frozen=True)
class TaskSpec:
    """One frozen task.

    Attributes:
        name: the task's name (``paper``); ``id`` adds the version (``paper-v1``).
        version: bumped whenever any other field changes.
        description: one line: what the task tests.
        preset: the config preset.
        overrides: dotted config overrides applied to the preset.
        train_layouts: UE layout seeds to train and tune on.
        eval_layouts: held-out UE layout seeds (at least 10, disjoint from ``train_layouts``).
        protocol: ``per-layout`` or ``per-episode`` (see the module docstring).
        start_mode: ``fixed`` (one random deployment per run, seeded by the run's seed) or
            ``random`` (a new start every episode).
        train_episodes: the training budget of a scored run (episodes of ``battery_steps``).
        eval_episodes: greedy evaluation episodes per (layout, seed).
        seeds: agent seeds per evaluation layout.
        metric: the per-run score (``coverage_final``: fraction of the discovered UEs served at
            the end of a greedy evaluation episode, mean over the evaluation episodes).
        altitude: ``matters`` or ``idle`` (the planner's best placement does not depend on it),
            as measured; where idle, ``one_level`` names the variant without altitude levels.
        one_level: name of the one-altitude-level variant, or ``""``.
        track: ``standard`` or ``paper`` (see :data:`TRACKS`); not hashed.
    """

    name: str
    version: int
    description: str
    preset: str = "paper"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    train_layouts: tuple[int, ...] = tuple(range(10))
    eval_layouts: tuple[int, ...] = tuple(range(1000, 1012))
    protocol: str = "per-layout"
    start_mode: str = "fixed"
    train_episodes: int = 10
    eval_episodes: int = 1
    seeds: tuple[int, ...] = (0,)
    metric: str = "coverage_final"
    altitude: str = "matters"
    one_level: str = ""
    track: str = "standard"

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", dict(self.overrides))
        object.__setattr__(self, "train_layouts", tuple(int(k) for k in self.train_layouts))
        object.__setattr__(self, "eval_layouts", tuple(int(k) for k in self.eval_layouts))
        object.__setattr__(self, "seeds", tuple(int(k) for k in self.seeds))
        check_task(self)

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    def config(self, seed: int = 0) -> Config:
        """The resolved config of a run with ``seed`` (the fixed start's seed)."""
        cfg = preset(self.preset).with_overrides(self.overrides)
        return cfg.with_overrides({"uav.start_mode": self.start_mode, "uav.start_seed": int(seed)})

    def to_dict(self) -> dict[str, Any]:
        """Every field, as plain JSON types."""
        data = dataclasses.asdict(self)
        data["overrides"] = {k: _plain(v) for k, v in sorted(self.overrides.items())}
        for key in ("train_layouts", "eval_layouts", "seeds"):
            data[key] = list(data[key])
        return data

    def spec_hash(self) -> str:
        """16 hex digits of SHA-256 over every field and the resolved config (seed 0).

        A config field added after tasks were published is left out while it holds the value
        that reproduces the code before it (:data:`HASH_NEUTRAL`), so a published task keeps its
        hash; set to anything else, it is hashed and the task is another task."""
        fields = {k: v for k, v in self.to_dict().items() if k not in UNHASHED}
        payload = {"task": fields, "config": _hashed_config(self.config(0).to_dict())}
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def metadata(self) -> dict[str, Any]:
        """What a run records about its task: id and hash."""
        return {"task": self.id, "task_hash": self.spec_hash()}

    def summary_line(self, rule: str = "") -> str:
        """One line for ``uavrl tasks``: id, hash, track, ``rule`` (whether it meets the headroom
        rule, as measured), protocol, start, layouts, budget and description."""
        return (
            f"{self.id:24s} {self.spec_hash()}  {self.track:8s} {rule:10s} "
            f"{self.protocol:11s} {self.start_mode:6s} "
            f"train {len(self.train_layouts):3d} / eval {len(self.eval_layouts):2d} layouts, "
            f"{self.train_episodes} ep.  {self.description}"
        )


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def check_task(task: TaskSpec) -> None:
    """Raise ConfigError for a malformed task (naming the field)."""
    where = f"task {task.name!r}"
    if task.protocol not in PROTOCOLS:
        raise ConfigError(f"{where}.protocol", task.protocol, "one of: " + ", ".join(PROTOCOLS))
    if task.start_mode not in START_MODES:
        raise ConfigError(f"{where}.start_mode", task.start_mode, "one of: " + ", ".join(START_MODES))
    if len(task.eval_layouts) < 10 or len(set(task.eval_layouts)) != len(task.eval_layouts):
        raise ConfigError(f"{where}.eval_layouts", list(task.eval_layouts), "at least 10 distinct seeds")
    if not task.train_layouts:
        raise ConfigError(f"{where}.train_layouts", [], "at least one seed")
    shared = sorted(set(task.train_layouts) & set(task.eval_layouts))
    if shared:
        raise ConfigError(f"{where}.eval_layouts", shared, "seeds not in train_layouts")
    if task.train_episodes < 1 or task.eval_episodes < 1 or not task.seeds:
        raise ConfigError(f"{where}.budget", task.train_episodes, ">= 1 episode, >= 1 seed")
    if task.metric not in METRICS:
        raise ConfigError(f"{where}.metric", task.metric, "one of: " + ", ".join(METRICS))
    if task.track not in TRACKS:
        raise ConfigError(f"{where}.track", task.track, "one of: " + ", ".join(TRACKS))
    if task.altitude not in ("matters", "idle"):
        raise ConfigError(f"{where}.altitude", task.altitude, "matters or idle")
    task.config(0)  # a bad preset or override raises here


# ----------------------------------------------------------------------------- the registry
# Layouts of the paper preset that give its 8 UAVs (BIRCH finds 6 to 10 clusters on others), for
# the per-episode task, whose observation and action spaces need one UAV count. Checked by a test.
EIGHT_UAV_TRAIN_LAYOUTS = (0, 4, 11, 13, 14, 22, 23, 26, 27, 28, 29, 34, 39, 45, 46, 47, 48, 54, 56)
EIGHT_UAV_EVAL_LAYOUTS = (1002, 1006, 1010, 1013, 1015, 1018, 1020, 1021, 1022, 1023, 1025, 1027)

GENERALIZE_V2_UAVS = 6
"""UAVs of ``generalize-v2``: as many as or fewer than the clusters BIRCH finds on its own on the
paper-voice layouts (6-9 on the 12 evaluation layouts, 7.6 on average; ``generalize-v1`` keeps
only the layouts where it finds 8), so a UAV's cluster is often wider than its circle centre
serves and the planner's placement gains more over it (``uavrl headroom``, docs/headroom.md)."""
_ONE_LEVEL = {"uav.altitude_max_m": 100.0}
_R1500 = {"uav.coverage_m": 1500.0, "clustering.threshold_m": 1200.0}
_NO_CAP = {"uav.coverage_m": 100_000.0, "clustering.threshold_m": 1200.0}
_VOICE = {"channel.rate_threshold_bps": VOICE_RATE_BPS}

_TASKS: dict[str, TaskSpec] = {}

BELOW_THE_RULE = (
    "suburban-voice-v1",
    "highrise-urban-voice-v1",
    "generalize-v1",
    "aftershock-v1",
    "mobile-v1",
    "disaster-v1",
    "disaster-v2",
)
"""Tasks below the headroom rule (``uavrl headroom``, docs/headroom.md), ranked on the paper's track
only: ``suburban-voice-v1`` (its threshold costs the circle centres 0.03 coverage),
``highrise-urban-voice-v1`` (planner - hover 0.10: nearly empty), and the dynamic tasks whose held
reference (the look-ahead reference, :mod:`uavrl.tasks.lookahead`, among its policies) is less than
0.10 above the best non-learning baseline, means over their 12 evaluation layouts: ``aftershock-v1``
0.092, ``disaster-v1`` 0.0995, ``disaster-v2`` 0.079. ``energy-v1``'s 0.168 comes from moving back
and forth, charged as steady flight (superseded). Measured on the 12 held-out layouts of the
standard split the standard track scores on (``uavrl headroom --split standard --all``, the
look-ahead reference on every layout): ``generalize-v1`` planner - best baseline 0.098 (0.102 on 3
of its own layouts) and ``mobile-v1`` held - best baseline 0.098 (0.105 on its own 12 layouts);
``energy-v2`` (0.121) and ``aftershock-v2`` (0.144) meet it there. ``disaster-v4`` (v3 with the
aftershocks drawn per layout and agent seed), the look-ahead reference on all 12 of its evaluation
layouts: held - hover 0.203, held - best baseline 0.115, and on its standard split's 12 held-out
layouts (``uavrl headroom --split standard --tasks disaster-v4 --all --lookahead``, the look-ahead
on all 12) 0.206 and 0.131: it meets the rule on both, by 0.003 and 0.006 over hovering (one
seed, no confidence interval), and is on the standard track."""
SUPERSEDED = {
    "energy-v1": "energy-v2",
    "disaster-v1": "disaster-v4",
    "disaster-v2": "disaster-v4",
    "disaster-v3": "disaster-v4",
    "aftershock-v1": "aftershock-v2",
    "suburban-voice-v1": "suburban-voice-v2",
    "highrise-urban-voice-v1": "highrise-urban-voice-v2",
}
"""Tasks a newer version replaces (still loadable by id and hash), on the paper's track only:
``energy-v1``'s reference gains by moving back and forth, charged as steady flight; ``disaster-v1``
and ``-v2`` are below the rule; ``disaster-v3`` (v2's flight physics, every survivor shared out
among the UAVs again at each aftershock) met it, but its evaluation saw one aftershock draw on every
layout (the episode's seed is shared), so ``disaster-v4`` draws them per layout and agent seed."""


def track_of_task(task_id: str) -> str:
    """The track a built-in task is registered on (see :data:`BELOW_THE_RULE`, :data:`SUPERSEDED`)."""
    return "paper" if task_id in BELOW_THE_RULE or task_id in SUPERSEDED else "standard"


def register_task(task: TaskSpec) -> TaskSpec:
    """Add a task (its id must be new: a changed task is a new version)."""
    if task.id in _TASKS and _TASKS[task.id] != task:
        raise ConfigError("task", task.id, "a new id (bump the version to change a task)")
    _TASKS[task.id] = task
    return task


def _v2_layouts(name: str) -> dict[str, tuple[int, ...]]:
    """The training and evaluation layouts of a version-2 dynamic task where they are its own
    (:data:`uavrl.tasks.dynamic.V2_LAYOUTS`), else none (the defaults)."""
    if name not in V2_LAYOUTS:
        return {}
    train, evals = V2_LAYOUTS[name]
    return {"train_layouts": train, "eval_layouts": evals}


def _builtin() -> None:
    register_task(
        TaskSpec(
            "paper",
            1,
            "the paper's faithful reading: 1200 m, rate_th 1 kbit/s (never binds), BIRCH clusters",
            altitude="idle",
            one_level="paper-1level",
            track="paper",  # solved: the coarse tabular learner reaches 0.99-1.00
        )
    )
    register_task(
        TaskSpec(
            "paper-1level",
            1,
            "paper with one altitude level (100 m): the same optimum, 21x fewer states",
            overrides=_ONE_LEVEL,
            altitude="idle",
            track="paper",
        )
    )
    register_task(
        TaskSpec(
            "paper-1500",
            1,
            "the text's other range: serving range 1500 m, BIRCH threshold 1200 m",
            overrides=_R1500,
            altitude="idle",
            track="paper",
        )
    )
    register_task(
        TaskSpec(
            "paper-rate",
            1,
            "service by the rate alone (no distance cap), rate_th 4.75 kbit/s (AMR voice)",
            overrides={**_NO_CAP, **_VOICE},
        )
    )
    for name in ("paper", "suburban", "urban", "dense-urban", "highrise-urban"):
        register_task(
            TaskSpec(
                f"{name}-voice",
                1,
                f"{name} channel, rate_th 4.75 kbit/s (AMR voice): SINR, LoS and altitude bind",
                preset=name,
                overrides=_VOICE,
                track=track_of_task(f"{name}-voice-v1"),
            )
        )
    register_task(
        TaskSpec(
            "highrise-urban-voice",
            2,
            "highrise-urban channel, rate_th 4.75 kbit/s (AMR voice), 24 UAVs: with BIRCH's 6-10 (v1) "
            "a UAV's cluster is too far for its SINR and 16-22 UEs separated hover from the planner",
            preset="highrise-urban",
            overrides={**_VOICE, "clustering.n_uavs": 24},
        )
    )
    register_task(
        TaskSpec(
            "suburban-voice",
            2,
            "suburban channel, rate_th 12.2 kbit/s (AMR 12.2, GSM enhanced full rate): at 4.75 kbit/s "
            "(v1) the threshold cost the circle centres only 0.03 coverage; here SINR binds",
            preset="suburban",
            overrides={"channel.rate_threshold_bps": FULL_RATE_VOICE_BPS},
        )
    )
    register_task(
        TaskSpec(
            "generalize",
            1,
            "paper-voice with a new 8-UAV layout every episode; scored on never-trained layouts",
            overrides=_VOICE,
            train_layouts=EIGHT_UAV_TRAIN_LAYOUTS,
            eval_layouts=EIGHT_UAV_EVAL_LAYOUTS,
            protocol="per-episode",
            track=track_of_task("generalize-v1"),
        )
    )
    register_task(
        TaskSpec(
            "generalize",
            2,
            "paper-voice with a new layout every episode and 6 UAVs (BIRCH's final clustering to 6; "
            "alone it finds 6-9 clusters, 7.6 on average): a cluster's circle centre leaves more of "
            "it unserved; scored on never-trained layouts",
            overrides={**_VOICE, "clustering.n_uavs": GENERALIZE_V2_UAVS},
            train_layouts=tuple(range(100)),
            protocol="per-episode",
            track=track_of_task("generalize-v2"),
        )
    )
    register_task(
        TaskSpec(
            "city-urban-voice",
            1,
            "urban-voice with the LoS sigmoid fitted to a procedural P.1410 urban city (street-level "
            "UEs): far less LoS at 15-60 degrees",
            preset="city-urban",
            overrides=_VOICE,
        )
    )
    # the standard track (a policy trained on a pool of layouts, scored on held-out ones) of the
    # two tasks above; the UAV count is fixed (clustering.n_uavs) so every layout has one
    _URBAN_3GPP = {**_VOICE, "channel.g2g_fading": "drawn", "clustering.n_uavs": 6, "users.n_users": 1200}
    register_task(
        TaskSpec(
            "urban-3gpp-generalize",
            1,
            "urban-3gpp with a new layout every episode (6 UAVs); scored on never-trained layouts",
            preset="urban-3gpp",
            overrides=_URBAN_3GPP,
            train_layouts=tuple(range(50)),
            protocol="per-episode",
        )
    )
    register_task(
        TaskSpec(
            "city-urban-generalize",
            1,
            "city-urban-voice with 8 UAVs and a new layout every episode; scored on never-trained layouts",
            preset="city-urban",
            overrides={**_VOICE, "clustering.n_uavs": 8},
            train_layouts=tuple(range(50)),
            protocol="per-episode",
        )
    )
    register_task(
        TaskSpec(
            "urban-3gpp",
            1,
            "TR 38.901 UMa TBSs at 46 dBm with the layout's LoS states and shadowing, 6 UAVs at "
            "30 dBm over Al-Hourani urban, 1200 UEs, rate_th 4.75 kbit/s",
            preset="urban-3gpp",
            overrides={
                **_VOICE,
                "channel.g2g_fading": "drawn",
                "clustering.n_uavs": 6,
                "users.n_users": 1200,
            },
        )
    )
    register_task(
        TaskSpec(
            "urban-3gpp",
            2,
            "urban-3gpp with the UAV-UE link's layout shadowing (TR 36.777 Table B-3 sigmas, "
            "Gudmundson-correlated) and TR 36.777's backhaul: a UAV whose backhaul SINR from the "
            "working TBSs is below 3 dB serves nobody; flight 100-300 m (Table B-3's range)",
            preset="urban-3gpp",
            overrides={
                **_VOICE,
                "channel.g2g_fading": "drawn",
                "clustering.n_uavs": 6,
                "users.n_users": 1200,
                "uav.altitude_max_m": 300.0,
                "channel.a2g_shadowing": "uma_av",
                "channel.backhaul_model": "uma_av",
                "channel.backhaul_interference": "tbs",
                "channel.backhaul_threshold_db": 3.0,
            },
        )
    )
    for name, (description, _, metric) in DYNAMIC_TASKS.items():
        register_task(
            TaskSpec(
                name,
                1,
                description,
                overrides=dynamic_overrides(name),
                metric=metric if metric in METRICS else "coverage_final",
                track=track_of_task(f"{name}-v1"),
            )
        )
        if name in V2:
            register_task(
                TaskSpec(
                    name,
                    2,
                    description.split(", TBS 1")[0] + V2_DESCRIPTIONS[name]
                    if name == "aftershock"
                    else V2_DESCRIPTIONS[name]
                    if name == "mobile"  # a new walk, not an addition to v1's
                    else description + V2_DESCRIPTIONS[name],
                    overrides={**dynamic_overrides(name), **V2[name]},
                    metric=metric if metric in METRICS else "coverage_final",
                    track=track_of_task(f"{name}-v2"),
                    **_v2_layouts(name),
                )
            )
        if name in V3:
            register_task(
                TaskSpec(
                    name,
                    3,
                    description + V2_DESCRIPTIONS[name] + V3_DESCRIPTIONS[name],
                    overrides={**dynamic_overrides(name), **V2[name], **V3[name]},
                    metric=metric if metric in METRICS else "coverage_final",
                    track=track_of_task(f"{name}-v3"),
                )
            )
        if name in V4:
            register_task(
                TaskSpec(
                    name,
                    4,
                    description + V2_DESCRIPTIONS[name] + V3_DESCRIPTIONS[name] + V4_DESCRIPTIONS[name],
                    overrides={**dynamic_overrides(name), **V2[name], **V3[name], **V4[name]},
                    metric=metric if metric in METRICS else "coverage_final",
                    track=track_of_task(f"{name}-v4"),
                )
            )


_builtin()


def tasks() -> dict[str, TaskSpec]:
    """Every registered task by id."""
    return dict(_TASKS)


def latest() -> dict[str, TaskSpec]:
    """The newest version of every task, by name."""
    out: dict[str, TaskSpec] = {}
    for t in _TASKS.values():
        if t.name not in out or t.version > out[t.name].version:
            out[t.name] = t
    return out


def get_task(name: str) -> TaskSpec:
    """A task by id (``paper-v1``) or by name (``paper``: its newest version)."""
    if name in _TASKS:
        return _TASKS[name]
    newest = latest()
    if name in newest:
        return newest[name]
    names = sorted({*_TASKS, *newest})
    raise ConfigError("task", name, "one of: " + ", ".join(names) + did_you_mean(str(name), names))


# ----------------------------------------------------------------------------- the standard track
STANDARD_SEEDS = (0, 1, 2)
"""Agent seeds of a standard-track cell (>= 3)."""
MIN_RUNS_PER_CELL = 30
"""Evaluation runs (layouts x seeds x episodes) a standard-track cell needs at least."""


@dataclass(frozen=True)
class StandardSplit:
    """The standard track's split of a task.

    Attributes:
        train_pool: layout seeds to train on (a new one every episode or every batch copy).
        eval_layouts: held-out layout seeds (>= 10), never in the pool.
        seeds: agent seeds per evaluation layout (>= 3).
        n_uavs: the UAV count every layout of the split gives (0: any).
    """

    train_pool: tuple[int, ...]
    eval_layouts: tuple[int, ...]
    seeds: tuple[int, ...]
    n_uavs: int

    def runs_per_cell(self, eval_episodes: int = 1) -> int:
        return len(self.eval_layouts) * len(self.seeds) * int(eval_episodes)


def standard_split(task: TaskSpec | str, fixed_n_uavs: bool = True) -> StandardSplit:
    """The standard track's split of a task registered on the standard track (see
    :func:`held_out_split` for the layouts); a task of the paper's track is a ConfigError naming
    the task, its track and the allowed one (it is not ranked there: saturated, below the headroom
    rule or superseded)."""
    task = get_task(task) if isinstance(task, str) else task
    if task.track != "standard":
        raise ConfigError(
            f"task {task.id!r}.track",
            task.track,
            "standard (the standard split ranks standard-track tasks only; "
            f"{task.id} is on the {task.track} track: use its per-layout protocol)",
        )
    return held_out_split(task, fixed_n_uavs)


def held_out_split(task: TaskSpec | str, fixed_n_uavs: bool = True) -> StandardSplit:
    """The standard track's protocol on any task, whatever its track (for studies, not rankings:
    :func:`standard_split` is the ranked one): the task's own layouts where every one gives the
    same UAV count (or ``fixed_n_uavs`` is False, for policies of any N); otherwise those of the
    task's layouts (training: seeds below 1000, evaluation: 1000 on, the same ranges) that give
    the UAV count of its first evaluation layout, extended with the next seeds of the same range
    until the pool has as many layouts as the task's and the evaluation at least as many (>= 10).

    Kept per process by the task's hash; the UAV counts come from :data:`UAV_COUNTS_FILE` where it
    holds the task's hash (so no deployment is planned), else each layout's deployment is planned.
    """
    task = get_task(task) if isinstance(task, str) else task
    digest = task.spec_hash()
    key = (digest, bool(fixed_n_uavs))
    if key not in _SPLITS:
        _SPLITS[key] = split_with_counts(task, lambda k: _uav_count(digest, task, k), key[1])
    return _SPLITS[key]


def split_with_counts(
    task: TaskSpec, count: Callable[[int], int], fixed_n_uavs: bool = True
) -> StandardSplit:
    """:func:`held_out_split` of ``task`` with ``count(layout)`` the UAV count of a layout's deployment."""
    if not fixed_n_uavs or task.protocol == "per-episode":
        n = 0 if not fixed_n_uavs else count(task.eval_layouts[0])
        return StandardSplit(task.train_layouts, task.eval_layouts, STANDARD_SEEDS, n)
    n = count(task.eval_layouts[0])
    train = _with_n(task, count, n, task.train_layouts, range(0, 1000), len(task.train_layouts))
    evals = _with_n(task, count, n, task.eval_layouts, range(1000, 2000), max(len(task.eval_layouts), 10))
    return StandardSplit(train, evals, STANDARD_SEEDS, n)


_SPLITS: dict[tuple[str, bool], StandardSplit] = {}
"""The splits computed in this process, by (task hash, ``fixed_n_uavs``)."""
_COUNTS: dict[tuple[str, int], int] = {}
"""The UAV counts known in this process, by (task hash, layout)."""
UAV_COUNTS_FILE = Path(__file__).with_name("uav_counts.json")
"""The UAV count of every layout each registered task's split visits, by task hash (written by
``python -m uavrl.tasks.uav_counts``, checked against planned deployments by its test)."""
_STORED: dict[str, dict[int, int]] | None = None


def stored_uav_counts() -> dict[str, dict[int, int]]:
    """:data:`UAV_COUNTS_FILE` read back: task hash -> layout -> UAV count ({} when absent)."""
    global _STORED
    if _STORED is None:
        try:
            data = json.loads(UAV_COUNTS_FILE.read_text())
            _STORED = {
                digest: {int(k): int(v) for k, v in entry["counts"].items()}
                for digest, entry in data["tasks"].items()
            }
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            _STORED = {}
    return _STORED


def planned_uav_count(task: TaskSpec, layout: int) -> int:
    """The UAV count of ``layout``'s deployment, planned now (BIRCH over the layout's UEs)."""
    from uavrl.world.deployment import plan_deployment

    return plan_deployment(make_scenario(task.config(0), int(layout))).n_uavs


def _uav_count(digest: str, task: TaskSpec, layout: int) -> int:
    """The UAV count of ``layout``'s deployment: read from :data:`UAV_COUNTS_FILE` where it holds
    the task's hash and the layout, else planned (kept per process either way)."""
    key = (digest, int(layout))
    if key not in _COUNTS:
        known = stored_uav_counts().get(digest, {})
        _COUNTS[key] = known[key[1]] if key[1] in known else planned_uav_count(task, key[1])
    return _COUNTS[key]


def _with_n(
    task: TaskSpec, count: Callable[[int], int], n: int, first: tuple[int, ...], more: range, want: int
) -> tuple[int, ...]:
    out = [k for k in first if count(k) == n]
    for k in more:
        if len(out) >= want:
            break
        if k not in out and k not in first and count(k) == n:
            out.append(k)
    if len(out) < want:
        raise ConfigError(f"task {task.id!r}.standard_split", n, f"{want} layouts with {n} UAVs in {more}")
    return tuple(out)


# ----------------------------------------------------------------------------- simulators
def make_simulator(
    task: TaskSpec | str,
    layout: int | None = None,
    seed: int = 0,
    split: str = "train",
    backend: str = "fast",
    record_trajectory: bool = False,
) -> Any:
    """A simulator of ``task``.

    ``per-layout``: the deployment of ``layout`` (default: the split's first layout), which must
    belong to ``split`` (``train`` or ``eval``). ``per-episode``: a
    :class:`uavrl.tasks.layouts.LayoutPerEpisode` over the split's pool (``layout`` must be None).
    """
    task = get_task(task) if isinstance(task, str) else task
    if split not in ("train", "eval"):
        raise ConfigError("split", split, "train or eval")
    pool = task.train_layouts if split == "train" else task.eval_layouts
    cfg = task.config(seed)
    if task.protocol == "per-episode":
        if layout is not None:
            raise ConfigError("layout", layout, f"None: task {task.id} draws a new layout every episode")
        return LayoutPerEpisode(cfg, pool, backend=backend, record_trajectory=record_trajectory)
    layout = pool[0] if layout is None else int(layout)
    if layout not in pool:
        raise ConfigError("layout", layout, f"one of the {split} layouts of {task.id}: {list(pool)}")
    return Simulator(
        scenario=make_scenario(cfg, layout), backend=backend, record_trajectory=record_trajectory
    )


__all__ = [
    "EIGHT_UAV_EVAL_LAYOUTS",
    "EIGHT_UAV_TRAIN_LAYOUTS",
    "MIN_RUNS_PER_CELL",
    "STANDARD_SEEDS",
    "StandardSplit",
    "TRACKS",
    "TaskSpec",
    "VOICE_RATE_BPS",
    "get_task",
    "held_out_split",
    "latest",
    "planned_uav_count",
    "make_simulator",
    "register_task",
    "split_with_counts",
    "standard_split",
    "stored_uav_counts",
    "tasks",
]
