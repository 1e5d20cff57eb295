"""How firmly a task meets the headroom rule: a bootstrap CI of each of its margins.

The rule (:data:`uavrl.experiments.board.headroom.RULE`) is read on means over a task's measured
layouts: planner - hover >= 0.20 and planner - best non-learning baseline >= 0.10 (on a dynamic
task the held reference in place of the planner), and where the radio is said to bind, the circle
centres at 1 bit/s - at the threshold >= 0.10. Each margin is a per-(layout, seed) difference of
two coverage fractions; its 95% CI here is the two-level bootstrap of
:func:`uavrl.experiments.stats.paired_difference_two_level`: the layouts drawn with replacement,
then each drawn layout's seeds (the rows of the same layout; one where a table holds one seed, as
every table measured so far does, and the CI is then the percentile bootstrap of the layout
margins). A baseline's value is one per layout, so the layout is the unit resampled.

What the CI form says (:func:`ci_label`), beside the verdict by the means (which decides the
track; this does not move a task):

- ``meets``: meets the rule by the means and every margin's lower 95% bound clears its threshold;
- ``meets (mean), within CI``: meets by the means, but a margin's lower bound is below its
  threshold (the layouts measured cannot tell it from a task that falls short);
- ``fails (mean), within CI``: falls short by the means, but every failing margin's upper bound
  reaches its threshold;
- ``fails``: a failing margin's upper bound is below its threshold, or the targets fail;
- with fewer than :data:`MIN_LAYOUTS` layouts (and no plain fail), ``meets (mean), < 5 layouts for
  a CI`` or ``fails (mean), < 5 layouts for a CI``: too few for the interval to be read.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

MIN_LAYOUTS = 5
"""Fewest layouts the CI form is read on: with fewer, a percentile bootstrap's interval covers well
under 95% (it is narrower than the t interval and takes few distinct values), so the form says so
instead (:data:`MEETS_FEW`, :data:`FAILS_FEW`)."""
MEETS_FEW = f"meets (mean), < {MIN_LAYOUTS} layouts for a CI"
FAILS_FEW = f"fails (mean), < {MIN_LAYOUTS} layouts for a CI"
MEETS = "meets"
MEETS_WITHIN = "meets (mean), within CI"
FAILS_WITHIN = "fails (mean), within CI"
FAILS = "fails"
CONFIDENCE = 0.95
"""The CI's level (two-sided percentile interval)."""


def margin_ci(
    rows: Sequence[dict[str, Any]], top: str, other: Any, confidence: float = CONFIDENCE, seed: int = 0
) -> dict[str, Any]:
    """The margin ``row[top] - other(row)`` (coverage fractions) over ``rows``: its mean over
    layouts of the layout means, the two-level bootstrap CI (``low``, ``high``) and the number of
    layouts and of (layout, seed) pairs; ``other`` is a row key or a function of the row. A row's
    layout is ``row["layout"]`` (a row without one is a layout of its own), its seed
    ``row.get("seed", 0)``. ``low`` and ``high`` are None with fewer than two layouts (no CI)."""
    from uavrl.experiments.stats import paired_difference_two_level

    get = other if callable(other) else (lambda r: r[other])
    x = np.array([float(r[top]) for r in rows])
    y = np.array([float(get(r)) for r in rows])
    layouts = np.array([int(r.get("layout", -1 - i)) for i, r in enumerate(rows)])  # unnamed: its own
    d = paired_difference_two_level(x, y, layouts, confidence=confidence, seed=seed)

    def kept(v: float) -> float | None:  # None, not NaN, in JSON (one layout: no CI)
        return float(v) if np.isfinite(v) else None

    return {
        "mean": kept(d["mean"]),
        "low": kept(d["low"]),
        "high": kept(d["high"]),
        "layouts": d["layouts"],
        "pairs": d["n"],
        "seeds": len({int(r.get("seed", 0)) for r in rows}),
    }


def static_margins_ci(rows: Sequence[dict[str, Any]], seed: int = 0) -> dict[str, dict[str, Any]]:
    """The CIs of a static task's three margins (keys as in its verdict: ``planner_minus_hover``,
    ``planner_minus_best_baseline``, ``radio_gap``) from its table's rows."""
    return {
        "planner_minus_hover": margin_ci(rows, "planner", "hover", seed=seed),
        "planner_minus_best_baseline": margin_ci(rows, "planner", "best_baseline", seed=seed),
        "radio_gap": margin_ci(rows, "circle_at_1bps", "circle_at_threshold", seed=seed),
    }


def dynamic_margins_ci(
    rows: Sequence[dict[str, Any]], baselines: Sequence[str], seed: int = 0
) -> dict[str, dict[str, Any]]:
    """The CIs of a dynamic task's two margins (``held_minus_hover``, ``held_minus_best_baseline``:
    the held reference over hovering and over the best of ``baselines`` on the same row)."""
    return {
        "held_minus_hover": margin_ci(rows, "held", "hover", seed=seed),
        "held_minus_best_baseline": margin_ci(
            rows, "held", lambda r: max(r[b] for b in baselines), seed=seed
        ),
    }


def ci_label(
    ci: dict[str, dict[str, Any]], thresholds: dict[str, float], ranked: bool, other_fails: bool = False
) -> tuple[str, list[str]]:
    """The rule's CI form (see the module docstring) and the margins whose CI holds their threshold
    (lower bound below it, upper bound at or above it). ``thresholds``: margin key -> threshold, the
    margins the rule checks; ``ranked``: the verdict by the means; ``other_fails``: a part of the rule
    with no CI fails (the targets). A margin with no CI (None bounds: one layout) counts as holding
    its threshold; a table of fewer than :data:`MIN_LAYOUTS` layouts is never ``meets``."""
    straddle, below = [], []
    for key, th in thresholds.items():
        c = ci[key]
        low, high = c.get("low"), c.get("high")
        if low is None or high is None:
            low, high = -np.inf, np.inf
        if high < th:
            below.append(key)
        elif low < th:
            straddle.append(key)
    layouts = min((int(c.get("layouts", 0)) for c in ci.values()), default=0)
    if layouts < MIN_LAYOUTS and not other_fails and not below:
        return (MEETS_FEW if ranked else FAILS_FEW), straddle
    if ranked:
        return (MEETS if not straddle else MEETS_WITHIN), straddle
    if other_fails or below:
        return FAILS, straddle
    return FAILS_WITHIN, straddle


def fmt_ci(c: dict[str, Any] | None) -> str:
    """``[low, high]`` to 3 decimals (empty where there is no CI)."""
    if not c or c.get("low") is None or c.get("high") is None:
        return ""
    return f"[{c['low']:.3f}, {c['high']:.3f}]"
