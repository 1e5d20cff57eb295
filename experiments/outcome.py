"""What a run learned, in a few lines: training coverage first vs last, the evaluation with its
confidence interval, and what needs no learning on the same layout beside it.

The yardsticks, on the run's own scenario, deployment and evaluation episodes:

- ``hover``: every UAV stays where it starts (the coverage of the start itself);
- ``mec_hover``: every UAV flies to its cluster's enclosing-circle centre at the best altitude
  (:class:`uavrl.agents.baselines.MECHoverAgent`);
- the reference planner (:mod:`uavrl.tasks.planner`, the leaderboard's score 1): the coverage of the best
  joint placement its offline search found, and the interference-free upper bound; cached by
  config hash, planner version and layout (:func:`planner_reference`).

With the paper's fixed start and a greedy policy every evaluation episode is the same episode;
episodes that print the same are shown once, with how many there were, and whether they are the same
episode (:func:`collapse_episodes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments import records
from uavrl.experiments.stats import percentile_ci

from uavrl.core.errors import ConfigError

EPISODE_KEYS = ("steps", "system_reward", "success", "coverage_final", "coverage_best", "tbs_rate_loss")


@dataclass
class LoadedRun:
    """A run directory read back: its spec, config, simulator and trained agent."""

    path: Path
    spec: dict[str, Any]
    config: Any
    simulator: Any
    agent: Any
    stored: Any = None  # the validated RunSpec


def load_run(run_dir: str | Path, load_agent: bool = True) -> LoadedRun:
    """Read ``run_spec.json`` (validated like input), rebuild the simulator and the saved agent.

    The agent file holds tensors or arrays only (nothing is unpickled); an agent that learns
    something must have its file (a missing, truncated or NaN file is a one-line FileError).
    """
    from uavrl.experiments.resume import SPEC_FILE, stored_spec

    from uavrl.core.loaders import read_json
    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    run = Path(run_dir)
    stored = stored_spec(run, "run directory")
    spec = read_json(run / SPEC_FILE, SPEC_FILE, dict)
    cfg = stored.scenario.config(stored.seed)
    sim = Simulator(scenario=make_scenario(cfg, stored.scenario.scenario_seed), record_trajectory=False)
    loaded = LoadedRun(run, spec, cfg, sim, None, stored)
    if load_agent:
        loaded.agent = saved_agent(loaded, sim)
    return loaded


def saved_agent(run: LoadedRun, sim: Any) -> Any:
    """The run's agent built for ``sim`` (the run's own or another layout's) with its saved state."""
    from uavrl.agents import registry
    from uavrl.agents.base import Agent

    from uavrl.core.errors import FileError

    stored = run.stored
    agent = registry.make_barred(stored.agent.name, lambda: sim, stored.agent.params, stored.seed)
    saved = run.path / f"agent{agent.file_suffix}"
    if type(agent).save is not Agent.save:  # the agent learns something: its file must be there
        from uavrl.core.loaders import file_problem

        problem = file_problem(saved)
        if problem == "missing":
            raise FileError(
                "agent file",
                saved,
                "missing (the run is unfinished or was moved)",
                "a finished run's agent",
            )
        if problem is not None:  # a FIFO, a device, a link out of the run: never read, never "missing"
            raise FileError("agent file", saved, problem, "the regular file the run wrote")
        agent.load(saved)
    return agent


def collapse_episodes(rows: Sequence[dict[str, Any]]) -> list[tuple[dict[str, Any], list[int]]]:
    """Evaluation rows grouped by identical outcome: ``[(first row, [episode indices]), ...]``."""
    groups: dict[tuple, tuple[dict[str, Any], list[int]]] = {}
    for r in rows:
        key = tuple(round(float(r[k]), 9) for k in EPISODE_KEYS)
        if key not in groups:
            groups[key] = (r, [])
        groups[key][1].append(int(r["eval_episode"]))
    return list(groups.values())


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): a percentile bootstrap CI of the mean (NaN bounds for fewer than 2)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if len(x) < 2:
        return m, math.nan, math.nan
    if np.ptp(x) == 0:
        return m, m, m
    return (m, *percentile_ci((x,), np.mean, confidence))


def format_ci(stat: tuple[float, float, float], fmt: str = "{:.3f}") -> str:
    """``"0.612 [0.580, 0.641]"`` (95% CI), or the point alone when there is no interval."""
    m, lo, hi = stat
    if not math.isfinite(m):
        return "n/a"
    if not math.isfinite(lo) or lo == hi:
        return fmt.format(m)
    return f"{fmt.format(m)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _shown(row: dict[str, Any]) -> tuple[str, ...]:
    """The cells of an evaluation row as the table prints them."""
    return (
        f"{int(row['steps']):6d}",
        f"{float(row['system_reward']):14.2f}",
        f"{int(row['success']):8d}",
        f"{float(row['coverage_final']):15.3f}",
        f"{float(row['coverage_best']):14.3f}",
        f"{float(row['tbs_rate_loss']):14.3f}",
    )


def evaluation_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The evaluation episodes as a table (episodes that print the same on one line), and the mean
    with its CI."""
    lines = ["episodes      n  steps  system_reward  success  coverage_final  coverage_best  tbs_rate_loss"]
    shown: dict[tuple[str, ...], list[int]] = {}
    for r in rows:
        shown.setdefault(_shown(r), []).append(int(r["eval_episode"]))
    for cells, eps in shown.items():
        lines.append(f"{_ranges(eps):11s} {len(eps):3d} " + " ".join(cells))
    cov = [float(r["coverage_final"]) for r in rows]
    if len(rows) > 1 and len(collapse_episodes(rows)) == 1:
        why = (
            f"all {len(rows)} evaluation episodes are the same episode (a fixed start and a greedy "
            f"policy): coverage {cov[0]:.3f}"
        )
    elif len(rows) > 1 and len(shown) == 1:
        why = (
            f"all {len(rows)} evaluation episodes end with the numbers shown (they differ only below "
            f"the precision shown): coverage {np.mean(cov):.3f}"
        )
    elif len(rows) > 1 and np.ptp(cov) == 0:
        why = f"final coverage {cov[0]:.3f} in every one of the {len(rows)} evaluation episodes"
    else:
        why = f"mean final coverage over {len(rows)} evaluation episodes: {format_ci(mean_ci(cov))} (95% CI)"
    lines.append(why)
    return lines


def _ranges(indices: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"``."""
    out: list[str] = []
    idx = sorted(indices)
    start = prev = idx[0]
    for i in idx[1:] + [None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        out.append(str(start) if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    text = ",".join(out)
    return text if len(text) <= 11 else f"{idx[0]}..{idx[-1]}"


def hover_agent(sim: Any) -> Any:
    """An agent whose every UAV hovers where it is, every step."""
    from uavrl.agents.baselines import _PlayingAgent

    from uavrl.world.grid import HOVER

    class _Hover(_PlayingAgent):
        name = "hover"

        def act(self, observation, simulator):  # noqa: ANN001, ANN201
            return np.full(simulator.n_uavs, HOVER, dtype=np.int64)

    return _Hover(sim)


def yardsticks(run: LoadedRun, episodes: int) -> dict[str, float]:
    """Mean final coverage of the no-learning answers on the run's layout and evaluation episodes."""
    from uavrl.agents.baselines import MECHoverAgent
    from uavrl.experiments.runner import evaluate

    from uavrl.engine.simulator import Simulator

    sim = Simulator(
        scenario=run.simulator.scenario, deployment=run.simulator.deployment, record_trajectory=False
    )
    episodes = max(int(episodes), 1)
    out = {}
    for name, agent in (("hover", hover_agent(sim)), ("mec_hover", MECHoverAgent(sim))):
        rows = evaluate(agent, sim, episodes, train_episode=-1)
        out[name] = float(np.mean([r["coverage_final"] for r in rows]))
    return out


YARDSTICK_NAMES = {
    "hover": "hover at the start",
    "mec_hover": "enclosing-circle centres (mec_hover)",
    "planner": "reference planner (offline search)",
    "bound": "interference-free upper bound",
}


@dataclass
class PlannerReference:
    """The reference planner's result on a run's layout and where it came from.

    Attributes:
        planner: coverage of the best placement found (:func:`uavrl.tasks.planner.plan`, restarts 3,
            the leaderboard's setting), held in the initial world.
        bound: the interference-free upper bound on any placement's coverage (NaN where undefined).
        source: ``"computed in 4.3 s"``, ``"cached (<file>)"`` or ``"skipped (--no-planner)"``.
    """

    planner: float
    bound: float
    source: str


def planner_reference(run: LoadedRun, use_cache: bool = True) -> PlannerReference:
    """The planner's coverage on the run's layout: from the leaderboard's committed cache or the
    user's cache (:func:`uavrl.experiments.board.references.user_references_path`) when a plan of the
    same resolved config, planner version and layout is there, else computed (a few seconds on
    the paper layout) and added to the user's cache (a cache that cannot be written is skipped)."""
    from uavrl.experiments.board import references

    key = references.plan_key(
        references.config_hash_of(run.config, first_state=True), run.simulator.scenario.seed
    )
    user = references.user_references_path()
    if use_cache:
        committed = Path(__file__).resolve().parents[1] / "docs"
        for path in (references.docs_cache_path(committed), user):
            entry = references.read_references(path).get(key)
            if entry is not None:
                return PlannerReference(entry["planner"], _nan(entry.get("bound")), f"cached ({path})")
    entry = references.plan_entry(run.simulator)
    source = f"computed in {entry['seconds']:.1f} s"
    if use_cache:
        cache = references.read_references(user)
        cache[key] = entry
        try:
            references.write_references(user, cache)
            source += f", cached in {user}"
        except OSError as exc:
            source += f", not cached in {user} ({exc.strerror or exc})"
        except ConfigError as exc:  # the cache path is a directory, a device, below a file
            source += f", not cached ({exc})"
    return PlannerReference(entry["planner"], _nan(entry.get("bound")), source)


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def train_summary(run_dir: str | Path, planner: bool = True) -> list[str]:
    """The lines ``uavrl train`` ends with: what the run learned, against what needs no learning
    and against the reference planner (``planner=False``: the planner is skipped, and says so)."""
    run_dir = Path(run_dir)
    episodes = records.read_csv(run_dir / records.EPISODES_FILE)
    evals = records.read_csv(run_dir / records.EVAL_FILE)
    lines = []
    if episodes:
        cov = np.array([float(r["coverage_final"]) for r in episodes])
        k = max(1, len(cov) // 10)
        lines.append(
            f"training final coverage: first {k} episodes {cov[:k].mean():.3f} -> last {k} "
            f"{cov[-k:].mean():.3f} (episodes {len(cov)})"
        )
    if evals:
        last = max(int(r["train_episode"]) for r in evals)
        final = [r for r in evals if int(r["train_episode"]) == last]
        lines.append(f"evaluation after {last} training episodes (greedy):")
        lines += ["  " + line for line in evaluation_lines(final)]
        run = load_run(run_dir, load_agent=False)
        sticks = yardsticks(run, len(final))
        learned = float(np.mean([float(r["coverage_final"]) for r in final]))
        lines.append("on the same layout and evaluation episodes, mean final coverage:")
        lines.append(f"  {'this agent (' + run.spec['agent']['label'] + ')':40s} {learned:.3f}")
        for name, value in sticks.items():
            lines.append(f"  {YARDSTICK_NAMES[name]:40s} {value:.3f}")
        lines += planner_lines(run if planner else None)
    return lines


def planner_lines(run: LoadedRun | None) -> list[str]:
    """The planner's and the bound's lines of a summary (``None``: skipped, and said so)."""
    if run is None:
        return [f"  {YARDSTICK_NAMES['planner']:40s}   -    skipped (--no-planner)"]
    ref = planner_reference(run)
    lines = [
        f"  {YARDSTICK_NAMES['planner']:40s} {ref.planner:.3f}  its placement held; {ref.source}",
    ]
    if math.isfinite(ref.bound):
        lines.append(f"  {YARDSTICK_NAMES['bound']:40s} {ref.bound:.3f}")
    return lines
