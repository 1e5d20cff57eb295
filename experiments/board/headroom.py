"""Each task's measured headroom: does it separate the planner from what learns nothing?

Per evaluation layout (seed 0, the task's evaluation episodes), in coverage (the fraction of the
discovered UEs served at the end of the episode):

- ``planner``: the reference planner's placement (cached plan), ``hover``: the UAVs hovering at the
  seed's deployment (score 0);
- the shipped non-learning policies played in the task: ``circle`` (``mec_hover``), ``greedy``,
  ``random_walk``; ``best_baseline`` is the best of them;
- ``targets``: the discovered UEs the UAVs are to serve;
- ``circle_at_threshold`` / ``circle_at_1bps``: the circle centres' coverage at the task's rate
  threshold and at 1 bit/s (same nodes, same layout): where the radio binds, the first is well
  below the second;
- ``bound``: the certified upper bound on any placement's coverage
  (:func:`uavrl.experiments.board.certified.certified_bound`, interference included) and
  ``interference_free``: the bound of each UAV alone (the plan cache's ``bound``).

The rule a ranked task meets (:func:`verdict`), on the mean over its measured layouts:
planner - hover >= 0.20, planner - best baseline >= 0.10, >= 100 targets on every layout, and,
for a task whose description says the radio binds, circle_at_1bps - circle_at_threshold >= 0.10.
Beside it, each margin's 95% bootstrap CI over the layouts and whether the rule still holds at the
CI's lower bounds (:mod:`uavrl.experiments.board.rule_ci`; reported, it moves no task).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments.board.held_reference import played
from uavrl.experiments.board.references import (
    hover_coverage,
    reference,
    reference_key,
    single_layout_sim,
    static_score,
)
from uavrl.experiments.board.rule_ci import fmt_ci, static_margins_ci

from uavrl.tasks.registry import TaskSpec

RULE = {"planner_minus_hover": 0.20, "planner_minus_best_baseline": 0.10, "targets": 100, "radio_binds": 0.10}
"""The ladder's thresholds (coverage fractions; targets: UEs per layout)."""
BASELINES = ("circle", "greedy", "random_walk")


def radio_said_to_bind(task: TaskSpec) -> bool:
    """Whether the task's description claims the rate threshold (SINR) binds."""
    return task.config().channel.rate_threshold_bps > 1000.0


def layout_headroom(
    task: TaskSpec,
    layout: int,
    cache: dict[str, Any],
    bounds: dict[str, Any] | None = None,
    compute_bounds: bool = True,
) -> dict[str, Any]:
    """The measured numbers of one evaluation layout (see the module docstring); ``bounds``: the
    certified-bound cache (computed where missing, or with ``compute_bounds=False`` only read
    where cached; None: no bound column)."""
    from uavrl.experiments.board.certified import bound_entry, tightest_entry

    from uavrl.tasks import planner

    ref = reference(task, layout, cache)
    sim = single_layout_sim(task, layout)
    centres = planner.circle_centres(sim)
    loose = task.config().with_overrides({"channel.rate_threshold_bps": 1.0})
    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    sim_1bps = Simulator(scenario=make_scenario(loose, layout), record_trajectory=False)
    row = {
        "task": task.id,
        "layout": int(layout),
        "planner": float(ref["planner"]),
        "hover": hover_coverage(task, layout, 0),
        "circle": played(task, layout, 0, "mec_hover"),
        "greedy": played(task, layout, 0, "greedy"),
        "random_walk": played(task, layout, 0, "random_walk"),
        "targets": int(sim.n_targets),
        "circle_at_threshold": static_score(sim, centres, "coverage_final"),
        "circle_at_1bps": static_score(sim_1bps, centres, "coverage_final"),
    }
    row["best_baseline"] = max(row[b] for b in BASELINES)
    row["interference_free"] = float(ref["bound"])
    # the certified bound needs a power that is a function of the offset alone (a power table): not
    # so with the UAV-UE link's layout shadowing, where the task has no bound column
    if bounds is not None and sim.config.channel.a2g_shadowing == "off":
        held = (
            bound_entry(task, layout, bounds, cache)
            if compute_bounds
            else tightest_entry(task, layout, bounds)
        )
        if held is not None:
            row["bound"] = float(held["coverage"])
    return row


def task_headroom(
    task: TaskSpec,
    cache: dict[str, Any],
    layouts: Sequence[int] | None = None,
    cached_only: bool = False,
    bounds: dict[str, Any] | None = None,
    compute_bounds: bool = True,
    after_layout: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """The task's rows and their means; ``cached_only``: only the layouts whose plan is cached;
    ``bounds``, ``compute_bounds``: the certified-bound cache (see :func:`layout_headroom`);
    ``after_layout(layout)``: called after each layout's row (a caller saves the caches there, so
    a run stopped inside a task keeps the layouts it finished)."""
    chosen = list(layouts if layouts is not None else task.eval_layouts)
    if cached_only:
        chosen = [L for L in chosen if reference_key(task, L) in cache]
    rows = []
    for L in chosen:
        rows.append(layout_headroom(task, L, cache, bounds, compute_bounds))
        if after_layout is not None:
            after_layout(int(L))
    keys = ("planner", "hover", "best_baseline", "circle", "greedy", "circle_at_threshold", "circle_at_1bps")
    keys += tuple(k for k in ("bound", "interference_free") if rows and all(k in r for r in rows))
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys} if rows else {}
    return {"task": task.id, "layouts": chosen, "rows": rows, "mean": mean, "verdict": verdict(task, rows)}


def verdict(task: TaskSpec, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Which parts of the rule the task meets on ``rows`` (means over the layouts; this decides the
    track), with each margin's 95% CI over the layouts and the rule's CI form (:func:`_add_ci`)."""
    if not rows:
        return {"ranked": False, "why": "no layout measured"}
    m = {k: float(np.mean([r[k] for r in rows])) for k in ("planner", "hover", "best_baseline")}
    out: dict[str, Any] = {
        "planner_minus_hover": m["planner"] - m["hover"],
        "planner_minus_best_baseline": m["planner"] - m["best_baseline"],
        "min_targets": int(min(r["targets"] for r in rows)),
        "radio_gap": float(np.mean([r["circle_at_1bps"] - r["circle_at_threshold"] for r in rows])),
        "radio_said_to_bind": radio_said_to_bind(task),
    }
    fails = []
    if out["planner_minus_hover"] < RULE["planner_minus_hover"]:
        fails.append("planner - hover")
    if out["planner_minus_best_baseline"] < RULE["planner_minus_best_baseline"]:
        fails.append("planner - best baseline")
    if out["min_targets"] < RULE["targets"]:
        fails.append("targets")
    if out["radio_said_to_bind"] and out["radio_gap"] < RULE["radio_binds"]:
        fails.append("radio does not bind")
    out["fails"] = fails
    out["ranked"] = not fails
    _add_ci(out, static_margins_ci(rows), radio=out["radio_said_to_bind"], other_fails="targets" in fails)
    return out


def _add_ci(out: dict[str, Any], ci: dict[str, Any], radio: bool = False, other_fails: bool = False) -> None:
    """Add to a verdict the 95% CI of each margin (``ci``), the rule's CI form (``at_ci``,
    :func:`uavrl.experiments.board.rule_ci.ci_label`) and the margins whose CI holds their
    threshold (``within_ci``). The track is still decided by ``ranked`` (the means)."""
    from uavrl.experiments.board.rule_ci import ci_label

    keys = [k for k in ci if k != "radio_gap"]  # the two margins, in the rule's order
    thresholds = dict(zip(keys, (RULE["planner_minus_hover"], RULE["planner_minus_best_baseline"])))
    if radio:
        thresholds["radio_gap"] = RULE["radio_binds"]
    out["ci"] = ci
    out["at_ci"], out["within_ci"] = ci_label(ci, thresholds, out["ranked"], other_fails)


def measured_verdicts(path: Path, split: str = "eval") -> dict[str, tuple[bool, list[str]]]:
    """Task id -> (whether it meets the headroom rule, the parts it fails), from a ``headroom.json``
    written by ``uavrl headroom`` ({} when it is absent or unreadable): as measured on each task's
    own evaluation layouts (``split="eval"``) or on its standard split's held-out layouts
    (``"standard"``, the section ``uavrl headroom --split standard`` writes)."""
    from uavrl.core.errors import FileError
    from uavrl.core.loaders import read_json

    try:
        table = read_json(path, "headroom table")
    except (FileError, ValueError):
        return {}
    if split == "standard":
        table = table.get("standard") if isinstance(table, dict) else None
        if not isinstance(table, dict):
            return {}
    verdicts = [(r.get("task"), r.get("verdict")) for r in table.get("static", []) if isinstance(r, dict)]
    dynamic = table.get("dynamic", {})
    if isinstance(dynamic, dict):
        verdicts += [(t, h.get("verdict")) for t, h in dynamic.items() if isinstance(h, dict)]
    out: dict[str, tuple[bool, list[str]]] = {}
    for tid, v in verdicts:
        if isinstance(tid, str) and isinstance(v, dict) and "ranked" in v:
            fails = v.get("fails") or ([] if v["ranked"] else [str(v.get("why", "not measured"))])
            out[tid] = (bool(v["ranked"]), [str(f) for f in fails])
    return out


CI_TEXT = (
    "`[95% CI]`: each margin's 95% percentile bootstrap CI over the layouts (2,000 resamples of the"
    " layouts, then of each drawn layout's seeds: one seed per layout here;"
    " `uavrl.experiments.board.rule_ci`). `at the 95% CI`: `meets` where the rule holds by the means"
    " and every lower bound clears its threshold; `meets (mean), within CI` where it holds by the means"
    " but a lower bound does not (the margins named); `fails (mean), within CI` where it fails by the"
    " means but every failing margin's upper bound reaches its threshold; else `fails`; on fewer than"
    " 5 layouts `< 5 layouts for a CI` (a percentile bootstrap of so few covers well under 95%). The"
    " track is"
    " decided by the means (`meets the rule`), as the rule is written; the CI form moves no task and"
    " says how firmly the measured layouts place it."
)
"""The paragraph under each headroom table saying what its CI columns are."""


def at_ci(verdict: dict[str, Any]) -> str:
    """A verdict's CI form for a table cell, with the margins whose CI holds their threshold."""
    label = verdict.get("at_ci")
    if not label:
        return ""
    within = verdict.get("within_ci") or []
    names = {
        "planner_minus_hover": "planner - hover",
        "planner_minus_best_baseline": "planner - best",
        "held_minus_hover": "held - hover",
        "held_minus_best_baseline": "held - best",
        "radio_gap": "radio gap",
    }
    shown = within if "within" in label else []  # a plain fail: some margin is below at its upper bound
    return label + (f" ({', '.join(names.get(k, k) for k in shown)})" if shown else "")


def markdown(
    results: Sequence[dict[str, Any]],
    command: str,
    measured_by: str | None = None,
    title: str = "# Task headroom",
    layouts: str = "evaluation layouts",
) -> str:
    """The headroom table as a markdown page: ``command`` (or ``measured_by``, markdown text naming
    the commands) measured it, on each task's ``layouts`` (the words for which layouts)."""
    said = measured_by if measured_by is not None else f"`{command}` (seed 0)"
    lines = [
        title,
        "",
        f"Measured by {said}. A task's layouts: those of its {layouts} whose"
        " reference plan is cached, the first K with `--first K`, every one with `--all`.",
        "Coverage fractions, means over the measured layouts. Rule for a ranked task: planner - hover"
        f" >= {RULE['planner_minus_hover']}, planner - best non-learning baseline >="
        f" {RULE['planner_minus_best_baseline']}, >= {RULE['targets']} targets on every layout, and where"
        f" the radio is said to bind, circle centres at 1 bit/s - at the threshold >= {RULE['radio_binds']}.",
        "`planner`: the layout's reference, the best placement known (the planner's plan, raised to a"
        " placement the certified bound's search stored where that covers more; `docs/tracks.md`).",
        "`bound`: the certified upper bound on the coverage of any placement, interference included"
        " (mean over the layouts; the method and why it is a bound: `docs/fidelity.md`, 'The certified"
        " coverage bound'; every evaluation layout: `uavrl headroom --bounds-only`); `bound / planner`:"
        " the ratio of the means, 1 where the planner is proved optimal; `interference-free`: the"
        " looser bound of each UAV alone.",
        CI_TEXT,
        "",
        "| task | layouts | planner | bound | bound / planner | interference-free | hover | best baseline |"
        " planner - hover | [95% CI] | planner - best | [95% CI] | min targets | circle @ th |"
        " circle @ 1 bit/s | meets the rule | fails | at the 95% CI |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        v, m = r["verdict"], r["mean"]
        if not r["rows"]:
            lines.append(f"| {r['task']} | 0 | | | | | | | | | | | | | | no | not measured | |")
            continue
        cells = [r["task"], str(len(r["rows"])), f"{m['planner']:.3f}"]
        bound, free = m.get("bound"), m.get("interference_free")
        cells.append(f"{bound:.3f}" if bound is not None else "")
        cells.append(f"{bound / m['planner']:.3f}" if bound is not None and m["planner"] > 0 else "")
        cells.append(f"{free:.3f}" if free is not None else "")
        cells += [f"{m[k]:.3f}" for k in ("hover", "best_baseline")]
        for k in ("planner_minus_hover", "planner_minus_best_baseline"):
            cells += [f"{v[k]:.3f}", fmt_ci((v.get("ci") or {}).get(k))]
        cells += [str(v["min_targets"]), f"{m['circle_at_threshold']:.3f}", f"{m['circle_at_1bps']:.3f}"]
        cells += ["yes" if v["ranked"] else "no", ", ".join(v["fails"]), at_ci(v)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
