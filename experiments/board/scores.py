"""Leaderboard statistics: normalised scores, per-task summaries (IQM, CI, probability of
improvement, optimality gap) and tuned-against-untuned comparisons paired by layout and seed."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from uavrl.agents import registry

BASELINE = "mec_hover"
"""The agent every other is compared with (probability of improvement)."""


def normalised(coverage: float, hover: float, best: float) -> float:
    """(coverage - hover) / (best - hover); NaN when the planner does not beat hovering."""
    span = best - hover
    return (coverage - hover) / span if span > 1e-12 else float("nan")


def layout_iqm_ci(rows: list[dict], values: Any) -> tuple[float, float, float]:
    """(IQM, low, high) of ``values`` (one per row of ``rows``) with the two-level bootstrap: the
    layouts resampled, then each drawn layout's runs (its seeds) (``stats.iqm_ci_two_level``, one
    task), as a baseline's runs of one layout are not independent of each other."""
    from uavrl.experiments import stats

    layouts = [r.get("layout", -1 - i) for i, r in enumerate(rows)]  # a row without one: its own
    return stats.iqm_ci_two_level([values], [layouts])


def summarize_task(results: dict[str, list[dict]]) -> dict[str, dict[str, float]]:
    """Per agent: IQM [CI] of the normalised score (the CI two-level, :func:`layout_iqm_ci`;
    ``low_runs``/``high_runs``: the runs resampled as if independent), P(improvement over
    mec_hover), gaps."""
    from uavrl.experiments import stats

    base = [r["score"] for r in results.get(BASELINE, [])]
    out = {}
    for agent, rows in results.items():
        scores = np.array([r["score"] for r in rows], dtype=float)
        cov = np.array([r["coverage"] for r in rows], dtype=float)
        gap_cov = np.array([r["planner"] - r["coverage"] for r in rows], dtype=float)
        point, low, high = layout_iqm_ci(rows, scores)
        _, low_runs, high_runs = stats.iqm_ci([scores])
        poi = stats.poi_ci([scores], [base]) if base and agent != BASELINE else (math.nan,) * 3
        finite = scores[np.isfinite(scores)]
        out[agent] = {
            "iqm": point,
            "low": low,
            "high": high,
            "low_runs": low_runs,
            "high_runs": high_runs,
            "coverage_iqm": stats.iqm(cov),
            "optimality_gap": float(np.mean(np.maximum(0.0, 1.0 - finite))) if len(finite) else math.nan,
            "coverage_gap": float(np.mean(gap_cov)) if len(gap_cov) else math.nan,
            "headroom": float(np.mean([r["planner"] - r["hover"] for r in rows]))
            if rows and all("hover" in r for r in rows)
            else math.nan,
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


def run_rows(
    spec: Any,
    result: dict[str, Any],
    best: dict[tuple[int, int], float],
    hover: dict[tuple[int, int], float],
    manifest: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """One row per evaluation layout of a run: the metric at the last budget point (``coverage``,
    its episodes, its normalised ``score``), the curve over the budget points and the absolute
    metric (the best point evaluated again with more episodes)."""
    points, absolute = result["points"], result.get("absolute") or {}
    wall = float(((manifest or {}).get("timing") or {}).get("wall_time_s", 0.0))
    rows = []
    for layout in spec.eval_layouts:
        key, pair = str(layout), (layout, spec.seed)

        def score(values: list[float], pair: tuple[int, int] = pair) -> tuple[float, float]:
            cov = float(np.mean(values)) if values else math.nan
            return cov, normalised(cov, hover[pair], best[pair])

        curve = []
        for p in points:
            cov, sc = score(p["layouts"][key])
            curve.append(
                {
                    "budget": p["budget"],
                    "uav_steps": p["uav_steps"],
                    "joint_steps": p["joint_steps"],
                    "train_episodes": p["episodes"],
                    "coverage": cov,
                    "score": sc,
                    "values": p["layouts"][key],
                }
            )
        last = curve[-1]
        abs_values = (absolute.get("layouts") or {}).get(key, [])
        abs_cov, abs_score = score(abs_values)
        rows.append(
            {
                "layout": layout,
                "seed": spec.seed,
                "coverage": last["coverage"],
                "episodes": last["values"],
                "planner": best[pair],
                "hover": hover[pair],
                "score": last["score"],
                "env_steps": last["uav_steps"],
                "joint_steps": last["joint_steps"],
                "unit": spec.unit,
                "curve": curve,
                "absolute": {
                    "coverage": abs_cov,
                    "score": abs_score,
                    "values": abs_values,
                    "budget": absolute.get("budget"),
                    "uav_steps": absolute.get("uav_steps"),
                },
                "wall_time_s": wall / max(len(spec.eval_layouts), 1),
            }
        )
    return rows


def curve_summary(results: dict[str, list[dict]]) -> dict[str, list[dict[str, Any]]]:
    """Per agent with a curve: at each budget point, the IQM and 95% two-level bootstrap CI
    (:func:`layout_iqm_ci`) of the normalised score over its runs, and the mean UAV transitions
    and joint steps they used."""

    out = {}
    for agent, rows in results.items():
        if not rows or "curve" not in rows[0]:
            continue
        by_point: dict[int, list[dict]] = {}
        for r in rows:
            for p in r["curve"]:
                by_point.setdefault(int(p["budget"]), []).append({**p, "layout": r["layout"]})
        points = []
        for budget, ps in sorted(by_point.items()):
            point, low, high = layout_iqm_ci(ps, np.array([p["score"] for p in ps], dtype=float))
            points.append(
                {
                    "budget": budget,
                    "unit": rows[0].get("unit", "episodes"),
                    "uav_steps": float(np.mean([p["uav_steps"] for p in ps])),
                    "joint_steps": float(np.mean([p["joint_steps"] for p in ps])),
                    "iqm": point,
                    "low": low,
                    "high": high,
                    "runs": len(ps),
                }
            )
        out[agent] = points
    return out


def absolute_summary(results: dict[str, list[dict]]) -> dict[str, dict[str, float]]:
    """Per agent with runs: IQM [95% CI] of the absolute metric's normalised score (the CI
    two-level, :func:`layout_iqm_ci`)."""

    out = {}
    for agent, rows in results.items():
        if not rows or "absolute" not in rows[0]:
            continue
        scores = np.array([r["absolute"]["score"] for r in rows], dtype=float)
        point, low, high = layout_iqm_ci(rows, scores)
        episodes = len(rows[0]["absolute"]["values"])
        out[agent] = {"iqm": point, "low": low, "high": high, "runs": len(rows), "episodes": episodes}
    return out


def fresh_run_rows(
    spec: Any, result: dict[str, Any], best: Callable[[int], float | None] | None = None
) -> list[dict[str, Any]]:
    """One row per fresh layout of a run (the standard track's fresh split): the mean metric over
    its evaluation episodes, hovering's there, the split's seed; with ``best`` (a layout's score 1,
    None where it is not known: :func:`fresh_best`), its ``planner`` and normalised ``score`` (NaN
    where unknown)."""
    fresh = result.get("fresh") or {}
    rows = []
    for key, values in (fresh.get("layouts") or {}).items():
        cov = float(np.mean(values)) if values else math.nan
        hover = float((fresh.get("hover") or {}).get(key, math.nan))
        top = best(int(key)) if best is not None else None
        rows.append(
            {
                "layout": int(key),
                "seed": spec.seed,
                "coverage": cov,
                "hover": hover,
                "split_seed": fresh.get("split_seed"),
                "planner": math.nan if top is None else float(top),
                "score": math.nan if top is None else normalised(cov, hover, float(top)),
            }
        )
    return rows


def fresh_summary(results: dict[str, list[dict]]) -> dict[str, dict[str, Any]]:
    """Per agent: IQM [95% CI] (two-level, :func:`layout_iqm_ci`) of the metric on the fresh
    layouts (raw), hovering's mean there, the
    layouts and split seeds; and, only where every fresh layout of the cell has its score 1 (the
    reference planner's plan in the plan cache), the normalised score's IQM [95% CI]
    (``normalised`` True; a cell is never normalised on some of its layouts and raw on others)."""

    out = {}
    for agent, rows in results.items():
        if not rows:
            continue
        cov = np.array([r["coverage"] for r in rows], dtype=float)
        point, low, high = layout_iqm_ci(rows, cov)
        planned = sum(1 for r in rows if math.isfinite(r.get("planner", math.nan)))
        cell = {
            "iqm": point,
            "low": low,
            "high": high,
            "hover_mean": float(np.mean([r["hover"] for r in rows])),
            "runs": len(rows),
            "split_seeds": sorted({int(r["split_seed"]) for r in rows if r.get("split_seed") is not None}),
            "planned": planned,
            "normalised": planned == len(rows),
        }
        if cell["normalised"]:
            s_point, s_low, s_high = layout_iqm_ci(rows, np.array([r["score"] for r in rows], dtype=float))
            cell.update({"score_iqm": s_point, "score_low": s_low, "score_high": s_high})
        out[agent] = cell
    return out
