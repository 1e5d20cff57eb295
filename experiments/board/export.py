"""What a leaderboard page is made of, in forms other tools read: the command that regenerates
it and the raw data in marl-eval's layout."""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from typing import Any

from uavrl.tasks.registry import TaskSpec

MARL_EVAL_ENV = "uavrl"
MARL_EVAL_METRICS = ("coverage", "normalised_score")


def page_command(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    layouts: int | None,
    sensitivity: bool,
    agent_episodes: dict[str, int] | None = None,
    sensitivity_tasks: Sequence[str] | None = None,
    budget_steps: Sequence[int] | None = None,
    agent_params: dict[str, dict[str, Any]] | None = None,
    docs: bool = False,
    standard: bool = False,
    fresh: int = 0,
    out: str | None = None,
) -> str:
    """The ``uavrl leaderboard`` command that gives a page: its tasks and agents named (the
    defaults change as tasks and agents are added), every budget and parameter, the sensitivity
    options, ``--docs`` when the page is a committed one. How the runs are launched (``--jobs``,
    ``--launcher``) and ``--resume`` change nothing on the page and are left out; ``--out`` only
    when given (the committed run directory of a committed page), else left to the reader."""
    parts = [
        "uavrl leaderboard",
        "--tasks " + ",".join(t.id for t in task_specs),
        "--agents " + ",".join(agent_names),
    ]
    if standard:
        parts.append("--standard")
    if fresh:
        parts.append(f"--fresh {int(fresh)}")
    if layouts:
        parts.append(f"--layouts {layouts}")
    if budget_steps:
        parts.append("--budget-steps " + ",".join(str(int(b)) for b in budget_steps))
    parts += [f"--agent-episodes {a}={e}" for a, e in sorted((agent_episodes or {}).items())]
    for agent, params in sorted((agent_params or {}).items()):
        parts += [shlex.quote(f"--agent-param={agent}.{k}={v}") for k, v in sorted(params.items())]
    if not sensitivity:
        parts.append("--no-sensitivity")
    elif sensitivity_tasks:
        parts.append("--sensitivity-tasks " + ",".join(sensitivity_tasks))
    if out:
        parts.append("--out " + shlex.quote(out))
    if docs:
        parts.append("--docs")
    return " ".join(parts)


def _per_episode_scores(row: dict[str, Any], values: list[float]) -> list[float]:
    span = row["planner"] - row["hover"]
    return [(v - row["hover"]) / span if span > 1e-12 else float("nan") for v in values]


def marl_eval_export(all_results: dict[str, dict[str, list[dict]]]) -> dict[str, Any]:
    """The raw-data layout marl-eval documents: environment -> task -> algorithm -> ``run_<k>``
    -> ``step_<k>`` (``step_count``: UAV transitions trained, and one value per evaluation
    episode of each metric) ..., then ``absolute_metrics`` (the best point evaluated with ten
    times the episodes), last, as marl-eval expects it.

    Every algorithm of a task gets the same steps (marl-eval's aggregation assumes it): a policy
    evaluated once (a non-learning agent, a reference) is repeated at each budget point of the
    task's longest curve, with that point's nominal budget as its ``step_count``; its absolute
    metric is that one evaluation.
    """
    env: dict[str, Any] = {}
    for task_id, agents in all_results.items():
        grid: list[int] = []
        for rows in agents.values():
            for r in rows:
                if len(r.get("curve", [])) > len(grid):
                    grid = [int(p["uav_steps"]) for p in r["curve"]]
        env[task_id] = {}
        for agent, rows in agents.items():
            runs = {}
            for k, r in enumerate(rows, start=1):
                curve = r.get("curve")
                steps: dict[str, Any] = {}
                if curve and len(curve) == len(grid or [0]):
                    for j, p in enumerate(curve, start=1):
                        steps[f"step_{j}"] = {
                            "step_count": int(p["uav_steps"]),
                            "coverage": [float(v) for v in p["values"]],
                            "normalised_score": _per_episode_scores(r, p["values"]),
                        }
                else:
                    for j, count in enumerate(grid or [int(r.get("env_steps", 0))], start=1):
                        steps[f"step_{j}"] = {
                            "step_count": int(count),
                            "coverage": [float(v) for v in r["episodes"]],
                            "normalised_score": _per_episode_scores(r, r["episodes"]),
                        }
                absolute = (r.get("absolute") or {}).get("values") or r["episodes"]
                steps["absolute_metrics"] = {
                    "coverage": [float(v) for v in absolute],
                    "normalised_score": _per_episode_scores(r, absolute),
                }
                runs[f"run_{k}"] = steps
            env[task_id][agent] = runs
    return {MARL_EVAL_ENV: env}
