"""The references a leaderboard score is normalised by, and the plan cache that keeps them.

- the coverage of the reference planner (:mod:`uavrl.tasks.planner`, score 1), of the UAVs hovering
  where they were deployed (score 0; per seed, the fixed start of that seed), of the circle
  centres, and the interference-free upper bound. Plans are cached by the hash of the resolved
  config, the planner's version and the layout (the planner is slow on a loaded machine and
  deterministic, so the committed cache ``docs/leaderboard/references.json`` ships with the code);
- on the dynamic tasks (the world changes during an episode) the references are episodes played
  in that world with the agents' evaluation seeds (:func:`dynamic_reference`): score 1 is the
  privileged re-planning planner (:mod:`uavrl.tasks.replan`, warm-started from the first state's plan,
  which the dynamic tasks of one first state share), score 0 the UAVs hovering at the seed's
  deployment, and ``planner_static`` (the first state's plan flown and hovered) beside them;
  cached per (layout, seed).

The cache is read and written only through :func:`read_references` and :func:`write_references`.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments import plan_cache
from uavrl.experiments.board import incumbents

from uavrl.engine.episode import service_time
from uavrl.tasks import planner, replan
from uavrl.tasks.registry import TaskSpec

PLANNER_VERSION = 1
"""Bumped whenever the planner's search changes (invalidates the cached references)."""
DOCS_CACHE = Path("leaderboard") / "references.json"
"""Where the committed plan cache sits under a docs folder."""


CACHE_DIR_ENV = "UAVRL_CACHE_DIR"
"""Environment variable naming the user's cache folder (default ``$XDG_CACHE_HOME/uavrl``, else
``~/.cache/uavrl``), where ``uavrl train`` keeps the plans it computed."""


def docs_cache_path(docs: Path) -> Path:
    """The committed plan cache under a docs folder."""
    return Path(docs) / DOCS_CACHE


def user_references_path() -> Path:
    """The user's plan cache: ``<cache folder>/references.json`` (see :data:`CACHE_DIR_ENV`)."""
    import os

    root = os.environ.get(CACHE_DIR_ENV)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "uavrl") if xdg else str(Path.home() / ".cache" / "uavrl")
    return Path(root) / "references.json"


def read_references(path: Path) -> dict[str, Any]:
    """A plan cache file read back: its sound entries only (:func:`uavrl.experiments.plan_cache.read_cache`;
    {} when absent or unreadable: a cache is never required, what is missing is computed again)."""
    return plan_cache.read_cache(path)


def write_references(path: Path, cache: dict[str, Any]) -> None:
    """Merge ``cache`` into the plan cache file under its lock
    (:func:`uavrl.experiments.plan_cache.save_cache`)."""
    plan_cache.save_cache(path, cache)


def load_references(docs: Path) -> dict[str, Any]:
    """The committed plan cache under ``docs`` ({} when absent)."""
    return read_references(docs_cache_path(docs))


DYNAMIC_SECTIONS = ("world", "energy", "mobility", "aftershock")
"""Config sections that change the world during an episode, not its first state (or its plan)."""


PLAN_FREE_FIELDS = ("uav.speed_mps",)
"""Fields outside the dynamics sections that no static plan reads (the cruise speed only times the
discovery sweep), left out of the first state's hash with them."""


def config_hash(task: TaskSpec, first_state: bool = False) -> str:
    """16 hex digits of SHA-256 over the fields of the task's resolved config that differ from
    the defaults: all a plan depends on, and unchanged when a new field is added with a default.

    ``first_state``: leave out the sections of the world's dynamics (``DYNAMIC_SECTIONS``), so
    the dynamic tasks of one first state share its static plan; a static task's hash is the same
    either way (those sections are at their defaults).
    """
    return config_hash_of(task.config(0), first_state)


def config_hash_of(config: Any, first_state: bool = False) -> str:
    """:func:`config_hash` of any resolved config, with the start seed set to 0 (a plan does not
    depend on where the UAVs start), so a run of a task's layout finds the plan the leaderboard
    cached for it."""
    from uavrl.core.config import Config

    cfg = config.with_overrides({"uav.start_seed": 0}).to_dict()
    default = Config().to_dict()
    changed = {
        f"{section}.{name}": value
        for section, fields in cfg.items()
        for name, value in fields.items()
        if default.get(section, {}).get(name) != value
        and not (first_state and (section in DYNAMIC_SECTIONS or f"{section}.{name}" in PLAN_FREE_FIELDS))
    }
    text = json.dumps(changed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def reference_key(task: TaskSpec, layout: int) -> str:
    """The cache key of a plan: the first state's config hash, the planner's version, the layout."""
    return plan_key(config_hash(task, first_state=True), layout)


def plan_key(config_digest: str, layout: int) -> str:
    """The cache key of a plan from a config hash (:func:`config_hash_of`) and a layout seed."""
    return f"{config_digest}/planner{PLANNER_VERSION}/{int(layout)}"


def reference(
    task: TaskSpec,
    layout: int,
    cache: dict[str, Any],
    restarts: int = 3,
    stored: Path | None = plan_cache.COMMITTED_DOCS,
) -> dict[str, Any]:
    """The reference of one layout of a static task (cached): the planner's plan, the circle
    centres' coverage and the interference-free bound; a plan computed here is raised to the best
    placement a search stored for the layout in the bound cache under ``stored`` (a docs folder,
    by default the repository's, found from the package and not from the current folder; None:
    none), re-scored by the simulator (:func:`uavrl.experiments.board.incumbents.raised_entry`),
    so score 1 is never below a placement the project has found."""
    from uavrl.world.grid import FlightGrid

    key = reference_key(task, layout)
    if key in cache and plan_cache.fits(cache[key], FlightGrid.from_config(task.config(0))):
        return cache[key]  # a plan of another grid is recomputed, never flown
    sim = single_layout_sim(task, layout)
    entry = plan_entry(sim, restarts)
    if stored is not None:
        found = incumbents.read_placements(stored).get((config_hash(task, first_state=True), int(layout)), [])
        entry = incumbents.raised_entry(entry, sim, found, task.metric) or entry
    cache[key] = entry
    return cache[key]


def plan_entry(sim: Any, restarts: int = 3) -> dict[str, Any]:
    """Run the planner and the bound on ``sim``'s layout: the cache entry (``seconds``: wall-clock)."""
    t0 = time.perf_counter()
    plan = planner.plan(sim, restarts=restarts)
    entry = {
        "planner": plan.coverage,
        "circle": plan.start_coverage,
        "bound": planner.interference_free_bound(sim),
        "positions": plan.positions.tolist(),
        "n_uavs": sim.n_uavs,
        "levels_used": sorted({int(z) for z in plan.positions[:, 2]}),
        "seconds": time.perf_counter() - t0,
    }
    return entry


def is_dynamic(task: TaskSpec) -> bool:
    """Whether ``task``'s world changes during an episode (walkers, aftershocks, an energy battery)."""
    from uavrl.world.dynamics import has_dynamics

    return has_dynamics(task.config())


def dynamic_reference_key(task: TaskSpec, layout: int, seed: int) -> str:
    """The cache key of a dynamic task's rollouts: config, planner and re-planner versions, layout,
    seed and the number of evaluation episodes."""
    return (
        f"{config_hash(task)}/planner{PLANNER_VERSION}-replan{replan.REPLAN_VERSION}/{layout}/"
        f"seed{seed}/eval{task.eval_episodes}"
    )


def dynamic_reference(
    task: TaskSpec, layout: int, seed: int, ref: dict[str, Any], cache: dict[str, Any]
) -> dict[str, Any]:
    """The references of a dynamic task, rolled out in its world (cached).

    The same simulator, start and episode seeds (``eval_seed(k)``) as an agent's evaluation:

    - ``planner`` (score 1): :class:`uavrl.tasks.replan.ReplanningPlanner`, warm-started from the cached
      static plan ``ref["positions"]``, re-planning at every aftershock and every 10 steps of
      mobility, holding by hovering or (an energy battery where moving is cheaper) dithering;
    - ``planner_static``: that static plan flown and hovered, never re-planned;
    - ``hover`` (score 0): every UAV hovering at the seed's deployment.

    Each value is the task's metric, the mean over the evaluation episodes; the episodes, the
    re-plans and their wall-clock (s) are kept beside them.
    """
    from uavrl.experiments.runner import eval_seed

    from uavrl.world.grid import HOVER

    key = dynamic_reference_key(task, layout, seed)
    if key in cache:
        return cache[key]
    sim = single_layout_sim(task, layout, seed)
    entry: dict[str, Any] = {"episodes": {}, "replans": [], "plan_seconds": [], "seconds": []}
    t0 = time.perf_counter()
    policies = {
        "planner": replan.ReplanningPlanner(sim, initial=np.asarray(ref["positions"]), replan=True),
        "planner_static": replan.ReplanningPlanner(
            sim, initial=np.asarray(ref["positions"]), replan=False, hold="hover"
        ),
    }
    for name, policy in policies.items():
        values = []
        for k in range(task.eval_episodes):
            r = replan.rollout(policy, sim, eval_seed(k))
            values.append(stats_metric(task, r.stats, sim.n_uavs))
            if name == "planner":
                entry["replans"].append(r.replans)
                entry["plan_seconds"].append(r.plan_seconds)
                entry["seconds"].append(r.seconds)
        entry["episodes"][name] = values
        entry[name] = float(np.mean(values))
    values = []
    for k in range(task.eval_episodes):
        sim.reset(seed=eval_seed(k))
        hold = np.full(sim.n_uavs, HOVER, dtype=np.int64)
        while not sim.done:
            sim.step(hold)
        values.append(stats_metric(task, sim.stats, sim.n_uavs))
    entry["episodes"]["hover"] = values
    entry["hover"] = float(np.mean(values))
    entry["total_seconds"] = time.perf_counter() - t0
    cache[key] = entry
    return entry


def stats_metric(task: TaskSpec, st: Any, n_uavs: int) -> float:
    """The task's metric of the episode whose statistics are ``st``."""
    row = {"coverage_final": st.coverage, "coverage_best": st.best_coverage}
    row.update(system_reward=st.system_return, steps=st.steps)
    return metric_value(task, row, n_uavs)


def single_layout_sim(task: TaskSpec, layout: int, seed: int = 0) -> Any:
    """A plain simulator of one layout of ``task`` (any split; per-episode tasks included)."""
    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    return Simulator(scenario=make_scenario(task.config(seed), layout), record_trajectory=False)


def static_score(sim: Any, positions: Any, metric: str) -> float:
    """The task's metric of a placement held for the whole horizon (the initial world).

    ``coverage_*``: the coverage there; ``service_time``: the mean over the UAVs of
    min(M_n / M_total_n, 1) there.
    """
    served = sim.set_positions(np.asarray(positions, dtype=np.int64)).served
    if metric == "service_time":
        return float(np.mean(np.minimum(served / sim.m_total, 1.0)))
    return sim.coverage(served)


def hover_coverage(task: TaskSpec, layout: int, seed: int) -> float:
    """The metric with the UAVs hovering at the deployment of ``seed`` (score 0)."""
    sim = single_layout_sim(task, layout, seed)
    return static_score(sim, sim.fixed_start, task.metric)


def planner_score(task: TaskSpec, layout: int, ref: dict[str, Any]) -> float:
    """The planner's placement in the task's metric (score 1)."""
    if task.metric != "service_time":
        return ref["planner"]
    if "planner_service" not in ref:
        ref["planner_service"] = static_score(single_layout_sim(task, layout), ref["positions"], task.metric)
    return ref["planner_service"]


def metric_value(task: TaskSpec, row: dict[str, Any], n_uavs: int) -> float:
    """The task's metric of one evaluation episode (a row of eval.csv)."""
    if task.metric == "service_time":
        battery = task.config().uav.battery_steps
        return service_time(float(row["system_reward"]), int(row["steps"]), n_uavs, battery)
    return float(row[task.metric])
