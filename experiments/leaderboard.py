"""The leaderboard: every agent on every task, scored against the reference planner.

For each task and each of its held-out evaluation layouts:

- the references: the coverage of the reference planner (:mod:`uavrl.planner`, score 1), of the
  UAVs hovering where they were deployed (score 0; per seed, the fixed start of that seed), of
  the circle centres, and the interference-free upper bound. Plans are cached by the hash of the
  resolved config, the planner's version and the layout in ``<docs>/leaderboard/references.json``
  (the planner is slow on a loaded machine and deterministic, so the cache is committed);
- on the dynamic tasks (the world changes during an episode) the references are episodes played
  in that world, with the agents' evaluation seeds (:func:`dynamic_reference`): score 1 is the
  privileged re-planning planner (:mod:`uavrl.replan`, warm-started from the first state's plan,
  which the dynamic tasks of one first state share), score 0 the UAVs hovering at the seed's
  deployment, and ``planner_static`` (the first state's plan flown and hovered) is reported beside
  them; cached per (layout, seed);
- every agent: ``per-layout`` tasks train it from scratch on the layout (``uavrl.tasks``) with
  the task's budget (non-learning agents: one episode, they learn nothing) through the harness
  (:func:`uavrl.experiments.runner.run_one`, so every run directory records the task id and hash);
  ``per-episode`` tasks train it on the training pool (a new layout every episode) and evaluate
  it on each evaluation layout.

Scores: normalised score (coverage - hover) / (planner - hover) per (layout, seed); per task the
IQM with a 95% stratified-bootstrap CI over layouts x seeds (:mod:`uavrl.experiments.stats`), the
probability of improvement over the circle-centre baseline (``mec_hover``), the optimality gap
(rliable's: mean of max(0, 1 - score)) and the mean coverage gap to the planner. Output:
``docs/leaderboard.md`` and ``docs/leaderboard/marl_eval.json`` (the raw-data layout marl-eval's
``data_process_pipeline`` reads: environment -> task -> algorithm -> run -> step / absolute
metrics).

Agents are taken from the registry by name (``--agents``; default: every registered agent), so
agents added later appear without a change here; tasks from the task registry (default: the
core tasks plus every task registered later).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.agents import registry

from uavrl import planner, replan
from uavrl.episode import service_time
from uavrl.errors import ConfigError, UavrlError
from uavrl.io import atomic_write_text, strict_json
from uavrl.tasks import TaskSpec, get_task, latest

PLANNER_VERSION = 1
"""Bumped whenever the planner's search changes (invalidates the cached references)."""

CORE_TASKS = ("paper", "paper-1500", "paper-rate", "paper-voice", "urban-voice", "generalize")
_BUILTIN_TASKS = (
    *CORE_TASKS,
    "paper-1level",
    "suburban-voice",
    "dense-urban-voice",
    "highrise-urban-voice",
)
NON_LEARNING = {"mec_hover", "random_walk", "greedy"}
"""Agents that learn nothing: one training episode (an agent class may also say ``learns = False``)."""
LAYOUT_BOUND = {"tabular"}
"""Agents whose state is tied to one deployment (cannot run ``per-episode`` tasks); an agent
class may also say ``layout_bound = True``."""
BASELINE = "mec_hover"
REFERENCE_ROWS = ("planner", "bound")
DYNAMIC_REFERENCE_ROWS = ("planner", "planner_static")
"""The reference rows of a dynamic task: the re-planning reference (score 1) and the static plan of
the first state flown and hovered, both rolled out in the dynamic world (:mod:`uavrl.replan`)."""


# ----------------------------------------------------------------------------- references
CACHE_DIR_ENV = "UAVRL_CACHE_DIR"
"""Environment variable naming the user's cache folder (default ``$XDG_CACHE_HOME/uavrl``, else
``~/.cache/uavrl``), where ``uavrl train`` keeps the plans it computed."""


def _cache_path(docs: Path) -> Path:
    return Path(docs) / "leaderboard" / "references.json"


def user_references_path() -> Path:
    """The user's plan cache: ``<cache folder>/references.json`` (see :data:`CACHE_DIR_ENV`)."""
    import os

    root = os.environ.get(CACHE_DIR_ENV)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "uavrl") if xdg else str(Path.home() / ".cache" / "uavrl")
    return Path(root) / "references.json"


_ENTRY_NUMBERS = ("planner", "circle", "bound", "hover", "planner_static", "planner_service", "n_uavs")


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _sound_entry(entry: Any) -> bool:
    """Whether a cache entry has the shape uavrl writes (a hand-edited or damaged one is recomputed)."""
    if not isinstance(entry, dict) or not _number(entry.get("planner")):
        return False
    if any(entry.get(k) is not None and not _number(entry[k]) for k in _ENTRY_NUMBERS):
        return False
    positions = entry.get("positions", [])
    return isinstance(positions, list) and all(
        isinstance(p, list) and len(p) == 3 and all(_number(v) for v in p) for p in positions
    )


def read_references(path: Path) -> dict[str, Any]:
    """A plan cache file read back ({} when absent or unreadable, damaged entries left out: a
    cache is never required, what is missing is computed again)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {k: v for k, v in data.items() if _sound_entry(v)}


def write_references(path: Path, cache: dict[str, Any]) -> None:
    """Write a plan cache file atomically (its folder created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(cache, indent=1, sort_keys=True))


def load_references(docs: Path) -> dict[str, Any]:
    return read_references(_cache_path(docs))


DYNAMIC_SECTIONS = ("world", "energy", "mobility", "aftershock")
"""Config sections that change the world during an episode, not its first state (or its plan)."""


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
    from uavrl.config import Config

    cfg = config.with_overrides({"uav.start_seed": 0}).to_dict()
    default = Config().to_dict()
    changed = {
        f"{section}.{name}": value
        for section, fields in cfg.items()
        for name, value in fields.items()
        if default.get(section, {}).get(name) != value and not (first_state and section in DYNAMIC_SECTIONS)
    }
    text = json.dumps(changed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def reference_key(task: TaskSpec, layout: int) -> str:
    """The cache key of a plan: the first state's config hash, the planner's version, the layout."""
    return plan_key(config_hash(task, first_state=True), layout)


def plan_key(config_digest: str, layout: int) -> str:
    """The cache key of a plan from a config hash (:func:`config_hash_of`) and a layout seed."""
    return f"{config_digest}/planner{PLANNER_VERSION}/{int(layout)}"


def reference(task: TaskSpec, layout: int, cache: dict[str, Any], restarts: int = 3) -> dict[str, Any]:
    """Planner, circle-centre and bound coverage of one evaluation layout (cached)."""
    key = reference_key(task, layout)
    if key in cache:
        return cache[key]
    cache[key] = plan_entry(single_layout_sim(task, layout), restarts)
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
    from uavrl.dynamics import has_dynamics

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

    - ``planner`` (score 1): :class:`uavrl.replan.ReplanningPlanner`, warm-started from the cached
      static plan ``ref["positions"]``, re-planning at every aftershock and every 10 steps of
      mobility, holding by hovering or (an energy battery where moving is cheaper) dithering;
    - ``planner_static``: that static plan flown and hovered, never re-planned;
    - ``hover`` (score 0): every UAV hovering at the seed's deployment.

    Each value is the task's metric, the mean over the evaluation episodes; the episodes, the
    re-plans and their wall-clock (s) are kept beside them.
    """
    from uavrl.experiments.runner import eval_seed

    from uavrl.grid import HOVER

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
            values.append(_stats_metric(task, r.stats, sim.n_uavs))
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
        values.append(_stats_metric(task, sim.stats, sim.n_uavs))
    entry["episodes"]["hover"] = values
    entry["hover"] = float(np.mean(values))
    entry["total_seconds"] = time.perf_counter() - t0
    cache[key] = entry
    return entry


def _stats_metric(task: TaskSpec, st: Any, n_uavs: int) -> float:
    row = {"coverage_final": st.coverage, "coverage_best": st.best_coverage}
    row.update(system_reward=st.system_return, steps=st.steps)
    return metric_value(task, row, n_uavs)


def single_layout_sim(task: TaskSpec, layout: int, seed: int = 0) -> Any:
    """A plain simulator of one layout of ``task`` (any split; per-episode tasks included)."""
    from uavrl.scenario import make_scenario
    from uavrl.simulator import Simulator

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


# ----------------------------------------------------------------------------- runs
def _learns(name: str) -> bool:
    return name not in NON_LEARNING and getattr(registry.get(name), "learns", True)


def _layout_bound(name: str) -> bool:
    return name in LAYOUT_BOUND or bool(getattr(registry.get(name), "layout_bound", False))


def train_episodes(task: TaskSpec, agent: str, agent_episodes: dict[str, int] | None = None) -> int:
    """The training budget of ``agent`` on ``task``: the task's, 1 for non-learners, or an override."""
    if agent_episodes and agent in agent_episodes:
        return int(agent_episodes[agent])
    return task.train_episodes if _learns(agent) else 1


def same_run(run_dir: Path, task: TaskSpec, episodes: int) -> bool:
    """Whether ``run_dir`` holds a run of ``task``'s id, effective config and budget.

    The spec hash also covers config fields added later with their defaults; a run recorded
    before such an addition is still the same run, so the recorded config is compared field by
    field instead (a field it lacks must be at its default; fields since removed are ignored).
    """
    from uavrl.experiments import records

    from uavrl.config import Config, read_yaml_mapping

    status = records.read_status(run_dir) if run_dir.exists() else {}
    if not status or status.get("task") != task.id or status.get("episodes_planned") != episodes:
        return False
    if status.get("task_hash") == task.spec_hash():
        return True
    try:
        recorded = read_yaml_mapping(run_dir / "config.yaml", "config file")
    except UavrlError:
        return False
    now, default = task.config(int(status.get("seed", 0))).to_dict(), Config().to_dict()
    for section, fields in now.items():  # fields the record lacks must be at their defaults
        for name, value in fields.items():
            if (recorded.get(section) or {}).get(name, default[section][name]) != value:
                return False
    return True


def per_layout_run(
    task: TaskSpec, agent: str, layout: int, seed: int, out: Path, resume: bool, episodes: int
) -> dict:
    """Train and evaluate one agent on one layout through the harness; returns its scores."""
    from uavrl.experiments import records
    from uavrl.experiments.runner import run_one
    from uavrl.experiments.spec import AgentSpec, Budget, RunSpec, task_scenario

    scenario = task_scenario(task, layout, name=task.id)
    budget = Budget(episodes=episodes, eval_episodes=task.eval_episodes, eval_every=0, checkpoint_every=0)
    run_dir = out / task.id / agent / f"layout{layout}-seed{seed}"
    if resume and not same_run(run_dir, task, episodes):
        resume = False  # another task, config or budget: run it again
    spec = RunSpec(
        "leaderboard",
        str(out),
        scenario,
        AgentSpec(agent, agent, {}),
        seed,
        budget,
        resume=resume,
        overwrite=not resume,
        directory=str(run_dir),
    )
    status = run_one(spec)
    scores = _final_scores(task, run_dir, episodes, status)
    if scores is None and resume:  # a finished run whose eval.csv was cut short: train it again
        status = run_one(dataclasses.replace(spec, resume=False, overwrite=True))
        scores = _final_scores(task, run_dir, episodes, status)
    if scores is None:
        raise ConfigError(
            "eval.csv", str(run_dir / records.EVAL_FILE), f"{task.eval_episodes} evaluation rows"
        )
    return {
        "coverage": scores[0],
        "steps": scores[1],
        "wall_time_s": float(status.get("wall_time_s", 0.0)),
        "env_steps": episodes * task.config().uav.battery_steps,
    }


def _final_scores(
    task: TaskSpec, run_dir: Path, episodes: int, status: dict
) -> tuple[list[float], list[int]] | None:
    """(metric, steps) of the final evaluation in ``run_dir``'s eval.csv; None unless every one of
    the task's evaluation episodes is there and parses."""
    from uavrl.experiments import records

    try:
        rows = [r for r in records.read_csv(run_dir / records.EVAL_FILE) if r["train_episode"] == episodes]
        if len(rows) != task.eval_episodes:
            return None
        return [metric_value(task, r, int(status["n_uavs"])) for r in rows], [int(r["steps"]) for r in rows]
    except (OSError, ValueError, KeyError, TypeError, UavrlError):
        return None


def finished_per_episode_run(
    run_dir: Path, task: TaskSpec, agent: str, seed: int, layouts: Sequence[int], episodes: int
) -> dict | None:
    """The results a finished per-episode run in ``run_dir`` recorded, if it is this very run.

    It is when its ``run.json`` names the task's id and spec hash, the agent, the seed and the
    budget, and holds every layout asked for; anything else (no file, another run, a file that
    does not parse) means the run is trained again.
    """
    try:
        meta = json.loads((run_dir / "run.json").read_text())
        same = (
            meta["task"] == task.id
            and meta["task_hash"] == task.spec_hash()
            and meta["agent"] == agent
            and int(meta["seed"]) == seed
            and int(meta["train_episodes"]) == episodes
        )
        results = {int(k): v for k, v in meta["results"].items()}
        if not same or not set(layouts) <= set(results):
            return None
        wall = float(meta["wall_time_s"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    out = {}
    for layout in layouts:
        cov, steps = results[layout]["coverage"], results[layout]["steps"]
        if not isinstance(cov, list) or not all(isinstance(c, (int, float)) for c in cov):
            return None
        out[layout] = {
            "coverage": [float(c) for c in cov],
            "steps": steps,
            "wall_time_s": wall / max(len(results), 1),
            "env_steps": episodes * task.config().uav.battery_steps,
        }
    return out


def per_episode_runs(
    task: TaskSpec,
    agent: str,
    seed: int,
    layouts: Sequence[int],
    out: Path,
    episodes: int,
    resume: bool = False,
) -> dict:
    """Train on the task's training pool (a new layout every episode), evaluate on each layout.

    With ``resume``, a finished run of the same task, agent, seed and budget is read back instead
    (:func:`finished_per_episode_run`); the run is trained again otherwise.
    """
    from uavrl.agents.base import EpisodeRecord, run_episode
    from uavrl.experiments.runner import eval_seed

    from uavrl.task_layouts import LayoutPerEpisode

    if resume:
        done = finished_per_episode_run(
            out / task.id / agent / f"seed{seed}", task, agent, seed, layouts, episodes
        )
        if done is not None:
            return done
    t0 = time.perf_counter()
    train_sim = LayoutPerEpisode(task.config(seed), task.train_layouts)
    model = registry.make(agent, train_sim, {}, seed)
    model.plan(episodes)
    seen: set[int] = set()

    def on_episode(record: EpisodeRecord) -> None:
        seen.add(train_sim.layout)

    model.learn(episodes, on_episode)
    if seen & set(task.eval_layouts):  # pragma: no cover - the pool is the training split
        raise RuntimeError(
            f"{task.id}: training saw evaluation layouts {sorted(seen & set(task.eval_layouts))}"
        )
    results = {}
    for layout in layouts:
        sim = single_layout_sim(task, layout, seed)
        cov, steps = [], []
        for k in range(task.eval_episodes):
            run_episode(model, sim, seed=eval_seed(k))
            cov.append(_stats_metric(task, sim.stats, sim.n_uavs))
            steps.append(sim.stats.steps)
        results[layout] = {"coverage": cov, "steps": steps}
    wall = time.perf_counter() - t0
    run_dir = out / task.id / agent / f"seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    meta = {
        **task.metadata(),
        "agent": agent,
        "seed": seed,
        "train_episodes": episodes,
        "train_layouts_seen": sorted(seen),
        "wall_time_s": wall,
        "results": {str(k): v for k, v in results.items()},
    }
    atomic_write_text(run_dir / "run.json", json.dumps(meta, indent=2))
    for v in results.values():
        v["wall_time_s"] = wall / max(len(results), 1)
        v["env_steps"] = episodes * task.config().uav.battery_steps
    return results


# ----------------------------------------------------------------------------- scores
def normalised(coverage: float, hover: float, best: float) -> float:
    """(coverage - hover) / (best - hover); NaN when the planner does not beat hovering."""
    span = best - hover
    return (coverage - hover) / span if span > 1e-12 else float("nan")


def summarize_task(results: dict[str, list[dict]]) -> dict[str, dict[str, float]]:
    """Per agent: IQM [CI] of the normalised score, P(improvement over mec_hover), gaps."""
    from uavrl.experiments import stats

    base = [r["score"] for r in results.get(BASELINE, [])]
    out = {}
    for agent, rows in results.items():
        scores = np.array([r["score"] for r in rows], dtype=float)
        cov = np.array([r["coverage"] for r in rows], dtype=float)
        gap_cov = np.array([r["planner"] - r["coverage"] for r in rows], dtype=float)
        point, low, high = stats.iqm_ci([scores])
        poi = stats.poi_ci([scores], [base]) if base and agent != BASELINE else (math.nan,) * 3
        finite = scores[np.isfinite(scores)]
        out[agent] = {
            "iqm": point,
            "low": low,
            "high": high,
            "coverage_iqm": stats.iqm(cov),
            "optimality_gap": float(np.mean(np.maximum(0.0, 1.0 - finite))) if len(finite) else math.nan,
            "coverage_gap": float(np.mean(gap_cov)) if len(gap_cov) else math.nan,
            "poi": poi[0],
            "poi_low": poi[1],
            "poi_high": poi[2],
            "runs": len(rows),
            "wall_time_s": float(sum(r.get("wall_time_s", 0.0) for r in rows)),
        }
    return out


def untuned_of(name: str) -> str | None:
    """The agent that agent ``name`` was tuned from (its class's ``untuned``), or None."""
    if name not in registry.available():
        return None
    return getattr(registry.get(name), "untuned", None)


def paired_scores(rows: list[dict], other: list[dict]) -> tuple[list[float], list[float]]:
    """The normalised scores of ``rows`` and ``other`` paired by layout and seed (the same
    deployment and evaluation episodes): one pair per (layout, seed) that both ran, in the order of
    ``rows``, each side the mean of its runs with that key (a task may list a seed twice)."""

    def by_key(runs: list[dict]) -> dict[tuple, list[float]]:
        out: dict[tuple, list[float]] = {}
        for r in runs:
            out.setdefault((r["layout"], r["seed"]), []).append(float(r["score"]))
        return out

    mine, theirs = by_key(rows), by_key(other)
    keys = [k for k in mine if k in theirs]
    return [float(np.mean(mine[k])) for k in keys], [float(np.mean(theirs[k])) for k in keys]


def tuned_pairs(results: dict[str, list[dict]]) -> dict[str, dict[str, Any]]:
    """Per tuned agent whose untuned agent also ran the task: the paired difference of their
    normalised scores (``stats.paired_difference``: mean, 95% CI, wins of n), and the untuned name."""
    from uavrl.experiments import stats

    out = {}
    for agent, rows in results.items():
        base = untuned_of(agent)
        if base is None or base not in results:
            continue
        diff = stats.paired_difference(*paired_scores(rows, results[base]))
        if diff["n"] > 0:  # at least one pair with both scores finite
            out[agent] = {"untuned": base, **diff}
    return out


def page_command(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    layouts: int | None,
    resume: bool,
    sensitivity: bool,
    agent_episodes: dict[str, int] | None = None,
    sensitivity_tasks: Sequence[str] | None = None,
) -> str:
    """The ``uavrl leaderboard`` command that gives a page: its tasks and agents named (the
    defaults change as tasks and agents are added), every budget override, the sensitivity
    options; ``--out`` and ``--docs`` are left to the reader."""
    parts = [
        "uavrl leaderboard",
        "--tasks " + ",".join(t.id for t in task_specs),
        "--agents " + ",".join(agent_names),
    ]
    if layouts:
        parts.append(f"--layouts {layouts}")
    parts += [f"--agent-episodes {a}={e}" for a, e in sorted((agent_episodes or {}).items())]
    if not sensitivity:
        parts.append("--no-sensitivity")
    elif sensitivity_tasks:
        parts.append("--sensitivity-tasks " + ",".join(sensitivity_tasks))
    if resume:
        parts.append("--resume")
    return " ".join(parts)


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def tuning_budgets(agents: Sequence[str]) -> str:
    """ " **Tuning**: ..." with the budget each tuned agent's shipped file states (empty if none)."""
    from uavrl.agents.sb3_agents import CONFIG_DIR

    parts = []
    for name in agents:
        # an agent built on a tuned one names that one's file (``tuned_config``)
        source = getattr(registry.get(name), "tuned_config", None) if name in registry.available() else None
        path = CONFIG_DIR / f"{source or name}.yaml"
        if ("_tuned" not in name and source is None) or not path.is_file():
            continue
        header = [line[1:].strip() for line in path.read_text().splitlines() if line.startswith("#")]
        kept = [h for h in header if h.startswith(("Budget per trial", "Trials:"))]
        first = next((i for i, h in enumerate(header) if h.startswith("Budget per trial")), len(header))
        where = " ".join(header[: max(first, 1)]).split(" tuned with Optuna ")[-1].rstrip(".")
        via = f", the parameters of `{source}`" if source and source != name else ""
        parts.append(f"`{name}` ({where}{via}; " + " ".join(kept) + ")")
    if not parts:
        return ""
    return (
        " **Tuning** (the studies behind the tuned agents, from their shipped files): "
        + "; ".join(parts)
        + "."
    )


def _cell(s: dict[str, float] | None) -> str:
    if s is None:
        return "n/a"
    ci = f" [{_fmt(s['low'])}, {_fmt(s['high'])}]" if np.isfinite(s["low"]) else ""
    return f"{_fmt(s['iqm'])}{ci}"


def marl_eval_export(all_results: dict[str, dict[str, list[dict]]]) -> dict[str, Any]:
    """The raw-data layout of marl-eval: env -> task -> algorithm -> run_k -> step_0 / absolute."""
    env: dict[str, Any] = {}
    for task_id, agents in all_results.items():
        env[task_id] = {}
        for agent, rows in agents.items():
            runs = {}
            for k, r in enumerate(rows):
                metrics = {"coverage": r["episodes"], "normalised_score": [r["score"]] * len(r["episodes"])}
                runs[f"run_{k}"] = {
                    "step_0": {"step_count": int(r.get("env_steps", 0)), **metrics},
                    "absolute_metrics": metrics,
                }
            env[task_id][agent] = runs
    return {"uavrl": env}


# ----------------------------------------------------------------------------- the command
def _default_tasks() -> list[str]:
    later = [name for name in latest() if name not in _BUILTIN_TASKS]
    return [*CORE_TASKS, *later]


def _default_agents() -> list[str]:
    """Every registered agent but those tuned for one task (``tuned_for``): name them to run them."""
    return [a for a in registry.available() if not getattr(registry.get(a), "tuned_for", None)]


def _one_torch_thread() -> None:
    """One intra-op thread for torch agents: the runs are many and small, the cores few."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a core dependency
        return
    torch.set_num_threads(1)


def run_leaderboard(
    tasks: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    out: str | Path = "runs/leaderboard",
    docs: str | Path = "docs",
    layouts: int | None = None,
    resume: bool = False,
    sensitivity: bool = True,
    agent_episodes: dict[str, int] | None = None,
    sensitivity_tasks: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run the leaderboard; write ``<docs>/leaderboard.md`` and the marl-eval JSON.

    ``sensitivity_tasks``: the tasks of the sensitivity table (default: every task run).
    """
    t_start = time.perf_counter()
    _one_torch_thread()
    task_names = list(tasks or _default_tasks())
    if task_names == ["all"]:
        task_names = list(latest())
    task_specs = [get_task(t) for t in task_names]  # unknown names fail before anything runs
    fewest = min(len(t.eval_layouts) for t in task_specs)
    if layouts is not None and not 1 <= layouts <= fewest:
        raise ConfigError("--layouts", layouts, f"1 to {fewest} (the evaluation layouts of every task run)")
    sens_specs = task_specs
    if sensitivity_tasks:
        sens_specs = []
        for name in sensitivity_tasks:
            try:
                sens_specs.append(get_task(name))
            except ConfigError as err:  # name the argument, keep the list of tasks
                raise ConfigError("--sensitivity-tasks", name, err.allowed) from None
    agent_names = list(agents or _default_agents())
    for a in agent_names:
        registry.get(a)
    for a, e in (agent_episodes or {}).items():
        registry.get(a)
        if isinstance(e, bool) or not isinstance(e, int) or e < 1:
            raise ConfigError(f"--agent-episodes {a}", e, "an integer >= 1")
    out, docs = Path(out), Path(docs)
    cache = load_references(docs)
    all_results: dict[str, dict[str, list[dict]]] = {}
    refs_of: dict[str, dict[int, dict]] = {}
    budgets: dict[str, set[int]] = {}
    for task in task_specs:
        eval_layouts = list(task.eval_layouts[: layouts or len(task.eval_layouts)])
        refs = {}
        for layout in eval_layouts:
            refs[layout] = reference(task, layout, cache)
            _save_cache(docs, cache)
            print(f"{task.id} layout {layout}: planner {refs[layout]['planner']:.3f}", flush=True)
        refs_of[task.id] = refs
        pairs = [(L, s) for L in eval_layouts for s in task.seeds]
        dynamic = is_dynamic(task)
        if dynamic:  # references rolled out in the changing world (uavrl.replan)
            dyn = {}
            for L, s in pairs:
                dyn[(L, s)] = dynamic_reference(task, L, s, refs[L], cache)
                _save_cache(docs, cache)
                d = dyn[(L, s)]
                print(
                    f"{task.id} layout {L} seed {s}: re-planning planner {d['planner']:.3f} "
                    f"(static plan {d['planner_static']:.3f}, hover {d['hover']:.3f}; "
                    f"{np.mean(d['replans']):.0f} re-plans, {np.mean(d['plan_seconds']):.1f} s planning)",
                    flush=True,
                )
            hover = {p: dyn[p]["hover"] for p in pairs}
            best = {p: dyn[p]["planner"] for p in pairs}
        else:
            hover = {(L, s): hover_coverage(task, L, s) for L, s in pairs}
            best = {(L, s): planner_score(task, L, refs[L]) for L, s in pairs}
        results: dict[str, list[dict]] = {}
        for agent in agent_names:
            if task.protocol == "per-episode" and _layout_bound(agent):
                print(f"{task.id}: {agent} skipped (its state is tied to one deployment)", flush=True)
                continue
            rows = []
            t0 = time.perf_counter()
            episodes = train_episodes(task, agent, agent_episodes)
            budgets.setdefault(agent, set()).add(episodes)
            for seed in task.seeds:
                if task.protocol == "per-layout":
                    per = {
                        L: per_layout_run(task, agent, L, seed, out, resume, episodes) for L in eval_layouts
                    }
                else:
                    per = per_episode_runs(task, agent, seed, eval_layouts, out, episodes, resume)
                for L, r in per.items():
                    cov = float(np.mean(r["coverage"]))
                    rows.append(
                        {
                            "layout": L,
                            "seed": seed,
                            "coverage": cov,
                            "episodes": r["coverage"],
                            "planner": best[(L, seed)],
                            "hover": hover[(L, seed)],
                            "score": normalised(cov, hover[(L, seed)], best[(L, seed)]),
                            "wall_time_s": r.get("wall_time_s", 0.0),
                            "env_steps": r.get("env_steps", 0),
                        }
                    )
            results[agent] = rows
            print(f"{task.id}: {agent} done in {time.perf_counter() - t0:.0f} s", flush=True)
        if dynamic:
            for ref in DYNAMIC_REFERENCE_ROWS:
                results[ref] = [
                    {
                        "layout": L,
                        "seed": s,
                        "coverage": dyn[(L, s)][ref],
                        "episodes": dyn[(L, s)]["episodes"][ref],
                        "planner": best[(L, s)],
                        "hover": hover[(L, s)],
                        "score": normalised(dyn[(L, s)][ref], hover[(L, s)], best[(L, s)]),
                        "wall_time_s": float(np.sum(dyn[(L, s)]["seconds"])) if ref == "planner" else 0.0,
                    }
                    for L, s in pairs
                ]
        for ref in () if dynamic else REFERENCE_ROWS if task.metric != "service_time" else ("planner",):
            results[ref] = [
                {
                    "layout": L,
                    "seed": s,
                    "coverage": planner_score(task, L, refs[L]) if ref == "planner" else refs[L][ref],
                    "episodes": [planner_score(task, L, refs[L]) if ref == "planner" else refs[L][ref]],
                    "planner": planner_score(task, L, refs[L]),
                    "hover": hover[(L, s)],
                    "score": normalised(
                        planner_score(task, L, refs[L]) if ref == "planner" else refs[L][ref],
                        hover[(L, s)],
                        planner_score(task, L, refs[L]),
                    ),
                }
                for L in eval_layouts
                for s in task.seeds
            ]
        all_results[task.id] = results
    sens = None
    if sensitivity:
        from uavrl.experiments.sensitivity import sensitivity_table

        sens = sensitivity_table(sens_specs, cache=cache, docs=docs)
        _save_cache(docs, cache)
    wall = time.perf_counter() - t_start
    summaries = {t: summarize_task(r) for t, r in all_results.items()}
    tuned = {t: tuned_pairs(r) for t, r in all_results.items()}
    command = page_command(
        task_specs, agent_names, layouts, resume, sensitivity, agent_episodes, sensitivity_tasks
    )
    md = render_markdown(
        task_specs, agent_names, summaries, refs_of, wall, layouts, sens, budgets, resume, tuned, command
    )
    (docs / "leaderboard").mkdir(parents=True, exist_ok=True)
    atomic_write_text(docs / "leaderboard.md", md)
    atomic_write_text(
        docs / "leaderboard" / "marl_eval.json", strict_json(marl_eval_export(all_results), indent=1)
    )
    atomic_write_text(
        docs / "leaderboard" / "scores.json",
        strict_json(
            {
                "summaries": summaries,
                "tuned_vs_untuned": tuned,
                "wall_time_s": wall,
                "tasks": [t.metadata() for t in task_specs],
            },
            indent=1,
        ),
    )
    print(md)
    return {"summaries": summaries, "wall_time_s": wall, "results": all_results}


def _save_cache(docs: Path, cache: dict[str, Any]) -> None:
    write_references(_cache_path(docs), cache)


def render_markdown(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    summaries: dict[str, dict[str, dict[str, float]]],
    refs_of: dict[str, dict[int, dict]],
    wall: float,
    layouts: int | None,
    sens: str | None,
    budgets: dict[str, set[int]] | None = None,
    resume: bool = False,
    tuned: dict[str, dict[str, dict[str, Any]]] | None = None,
    command: str | None = None,
) -> str:
    """The leaderboard page (``tuned``: per task, :func:`tuned_pairs`; ``command``: the command
    that gives it, default :func:`page_command` without the options it cannot know)."""
    budget_text = "; ".join(
        f"{a} {'/'.join(str(e) for e in sorted(b))}" for a, b in sorted((budgets or {}).items())
    )
    n_layouts = {t.id: len(refs_of[t.id]) for t in task_specs}
    cols = [*agent_names, *REFERENCE_ROWS]
    if any(summaries[t.id].get("planner_static") for t in task_specs):
        cols.append("planner_static")
    lines = [
        "# Leaderboard",
        "",
        "Generated by `"
        + (command or page_command(task_specs, agent_names, layouts, resume, sens is not None))
        + f"` in {wall / 60:.1f} min wall-clock on a shared 2-core machine (loaded by other jobs; "
        "timings are not comparable across rows)"
        + (
            ": with `--resume` that is this invocation's time, finished runs read back cost nothing "
            "in it, and the wall-clock column below is each run's own."
            if resume
            else "."
        ),
        "",
        "**Score**: the task's metric normalised, 0 = the UAVs hovering where they were deployed, 1 = the "
        "reference planner (`uavrl.planner`: coordinate ascent from the circle centres with "
        "restarts, never below them); IQM over evaluation layouts x seeds with a 95% "
        "stratified-bootstrap CI. `bound` is the interference-free upper bound in the same units "
        "(above 1 where the planner may be short of the optimum). The metric is the final coverage, "
        "except `service_time` tasks (mean served fraction per UAV over the horizon). On the dynamic "
        "tasks (the world changes during the episode) the references are rolled out in that world "
        "with the agents' evaluation seeds (`uavrl.replan`): 1 = the privileged re-planning planner "
        "(re-plans at every aftershock and every 10 steps while users walk, flies there within the "
        "action constraints, holds by hovering or, where moving costs less energy than hovering, "
        "by moving back and forth), 0 = hovering at the deployment; `planner_static` is the first "
        "state's plan flown and hovered, never re-planned. "
        "**Budgets**: learners train "
        + ", ".join(
            sorted(
                {
                    f"{t.train_episodes} episodes ({t.train_episodes * t.config().uav.battery_steps} "
                    "joint steps)"
                    for t in task_specs
                }
            )
        )
        + " per run, from scratch, on each held-out layout (`per-layout` tasks) or on the training "
        "pool (`generalize`); non-learning agents play 1 episode; "
        + ", ".join(sorted({f"{t.eval_episodes} greedy evaluation episodes" for t in task_specs}))
        + f" per run. Training episodes per agent: {budget_text}. These are small budgets chosen to "
        "fit the machine: they rank sample "
        "efficiency, not what an agent reaches when trained to convergence (docs/analysis.md: "
        "the tabular agent needs ~5600 episodes on a 50 m grid)." + tuning_budgets(agent_names),
        "",
        "| task | layouts x seeds | " + " | ".join(cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    for t in task_specs:
        s = summaries[t.id]
        cells = [_cell(s.get(a)) for a in cols]
        lines.append(f"| `{t.id}` | {n_layouts[t.id]} x {len(t.seeds)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Coverage, optimality gap and probability of improvement",
        "",
        "Per task and agent: IQM of the final coverage (fraction of the discovered UEs served), the "
        "optimality gap (rliable's: mean of max(0, 1 - score)), the mean coverage gap to the "
        f"planner, and P(agent > `{BASELINE}`) on the normalised score with its 95% CI.",
        "",
        "| task | agent | coverage (IQM) | optimality gap | coverage gap to planner | P(> mec_hover) "
        "| runs | wall-clock (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in task_specs:
        for a in cols:
            s = summaries[t.id].get(a)
            if s is None:
                why = "not a reference of this task" if a in (*REFERENCE_ROWS, "planner_static") else ""
                lines.append(f"| `{t.id}` | {a} | n/a ({why or 'cannot run this task'}) | | | | 0 | |")
                continue
            poi = (
                f"{_fmt(s['poi'])} [{_fmt(s['poi_low'])}, {_fmt(s['poi_high'])}]"
                if np.isfinite(s["poi"])
                else ""
            )
            lines.append(
                f"| `{t.id}` | {a} | {_fmt(s['coverage_iqm'], 3)} | {_fmt(s['optimality_gap'])} | "
                f"{_fmt(s['coverage_gap'], 3)} | {poi} | {s['runs']} | {s['wall_time_s']:.0f} |"
            )
    pairs = [(t, a, p) for t in task_specs for a, p in (tuned or {}).get(t.id, {}).items()]
    if pairs:
        lines += [
            "",
            "## Tuned against untuned, paired by layout and seed",
            "",
            "Per task: the mean over runs of the tuned agent's normalised score minus the untuned "
            "agent's on the same layout and seed, its 95% bootstrap CI, and on how many of the paired "
            "runs the tuned agent scores higher (each at the budget the page states for it).",
            "",
            "| task | tuned | untuned | mean score difference [95% CI] | tuned higher |",
            "|---|---|---|---|---|",
        ]
        for t, a, p in pairs:
            ci = f" [{_fmt(p['low'])}, {_fmt(p['high'])}]" if np.isfinite(p["low"]) else ""
            lines.append(
                f"| `{t.id}` | {a} | {p['untuned']} | {_fmt(p['mean'])}{ci} | {p['wins']} of {p['n']} |"
            )
    lines += ["", "## The tasks", ""]
    lines += ["| task | spec hash | protocol | altitude | description |", "|---|---|---|---|---|"]
    for t in task_specs:
        levels = sorted({z for r in refs_of[t.id].values() for z in r["levels_used"]})
        alt = f"{t.altitude} (planner uses levels {levels})"
        if t.one_level:
            alt += f"; one-level variant `{t.one_level}`"
        lines.append(f"| `{t.id}` | `{t.spec_hash()}` | {t.protocol} | {alt} | {t.description} |")
    if sens:
        lines += ["", sens]
    lines += [
        "",
        "Raw scores in the layout marl-eval reads: `docs/leaderboard/marl_eval.json` "
        "(`marl_eval.utils.data_processing_utils.data_process_pipeline`); per-run metadata (task id "
        "and spec hash) in each run directory's `run.json`.",
        "",
    ]
    return "\n".join(lines)
