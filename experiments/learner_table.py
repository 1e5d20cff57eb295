"""One table of several ``learner_results --normalise`` studies: the normalised score at given budgets.

``python -m uavrl.experiments.learner_table --budgets 1e5,1e6,1e7 --md PAGE A.json B.json ...``

Per study (one row): the task, the learner and its configuration, the seeds, and at each budget
(UAV transitions) the normalised score of the study's last evaluation at or below it (every seed's
curve evaluated at the same training-episode counts): the IQM over (layout, seed) pairs with its
95% stratified-bootstrap CI (:func:`uavrl.experiments.stats.iqm_ci`), the circle centres' IQM on
the same pairs, the training wall-clock per seed at the last evaluation and the whole command's.

The normalised score is the leaderboard's, (metric - hovering at the deployment) / (the task's
reference - hovering) per (layout, seed) (:func:`uavrl.experiments.board.scores.normalised`),
recomputed from the reference and hovering values each study stored (``summary.normalised``), so
the page needs no planning and no training. A study without them (run without ``--normalise``)
is refused in one line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments.board.scores import normalised
from uavrl.experiments.commands.common import Parser, number_list, path_arg
from uavrl.experiments.stats import iqm, iqm_ci

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text


def read_study(path: Path) -> dict[str, Any]:
    """A ``learner_results --normalise`` JSON file, refused in one line if it is not one."""
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError("study", str(path), f"a readable learner_results JSON file ({err})") from None
    summary = record.get("summary") if isinstance(record, dict) else None
    norm = summary.get("normalised") if isinstance(summary, dict) else None
    if not isinstance(norm, dict) or not {"planner", "hover"} <= set(norm) or "runs" not in record:
        raise ConfigError("study", str(path), "a learner_results JSON file written with --normalise")
    problem = _study_problem(record)
    if problem:
        raise ConfigError(
            "study", str(path), f"a learner_results JSON file written with --normalise ({problem})"
        )
    return record


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _study_problem(record: dict[str, Any]) -> str:
    """What makes ``record`` unreadable as a study (its first problem), or "" when nothing does:
    every field the table reads, with finite numbers, and a hovering and reference value for
    every (layout, seed) pair it scores."""
    norm = record["summary"]["normalised"]
    hover, planner = norm.get("hover"), norm.get("planner")
    if not isinstance(hover, dict) or not isinstance(planner, dict):
        return "summary.normalised.hover and .planner: values by layout"
    if not isinstance(record.get("task"), str) or not isinstance(record.get("agent"), str):
        return "task and agent: names"
    if "wall_seconds" in record and not _finite(record["wall_seconds"]):
        return f"wall_seconds: a finite number, the file has {record['wall_seconds']!r}"
    runs = record["runs"]
    if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) for r in runs):
        return "runs: a non-empty list of runs"
    for r in runs:
        seed, curve = r.get("seed"), r.get("curve")
        if not isinstance(seed, int) or isinstance(seed, bool):
            return f"runs[].seed: an integer, the file has {seed!r}"
        if not isinstance(curve, list) or not curve:
            return f"seed {seed}'s curve: a non-empty list of evaluations"
        scored = [r.get("circle")]
        for c in curve:
            if not isinstance(c, dict) or not all(
                _finite(c.get(k)) for k in ("episodes", "uav_transitions", "train_seconds")
            ):
                return (
                    f"seed {seed}'s curve: evaluations with finite episodes, uav_transitions, train_seconds"
                )
            scored.append(c.get("layouts"))
        for values in scored:
            if not isinstance(values, dict) or not values:
                return f"seed {seed}: scores by layout in its curve and circle"
            for key, v in values.items():
                if not (isinstance(key, str) and key.lstrip("-").isdigit()) or not _finite(v):
                    return f"seed {seed}: finite scores by layout, the file has {key!r}: {v!r}"
                h, ref = hover.get(f"{int(key)}/{seed}"), planner.get(str(int(key)))
                if not (_finite(h) and _finite(ref)):
                    return (
                        f"summary.normalised: finite hover and planner values for layout {key}, seed {seed}"
                    )
    return ""


def pair_scores(record: dict[str, Any], values_of: Any) -> list[float]:
    """The normalised score of every (layout, seed) pair; ``values_of(run)``: {layout: metric}."""
    norm = record["summary"]["normalised"]
    out = []
    for run in record["runs"]:
        values = values_of(run)
        for key in sorted(values, key=int):
            hover = norm["hover"][f"{int(key)}/{run['seed']}"]
            out.append(normalised(float(values[key]), hover, norm["planner"][str(int(key))]))
    return out


def at_budget(record: dict[str, Any], budget: float) -> dict[str, Any] | None:
    """The study's last evaluation whose UAV transitions are at or below ``budget`` on every seed:
    its normalised IQM [CI] over (layout, seed) pairs, its transitions and training seconds."""
    runs = record["runs"]
    n = min(len(r["curve"]) for r in runs)
    fits = [i for i in range(n) if all(r["curve"][i]["uav_transitions"] <= budget for r in runs)]
    fits = [i for i in fits if all(r["curve"][i]["episodes"] > 0 for r in runs)]  # not the untrained row
    if not fits:
        return None
    i = fits[-1]
    scores = pair_scores(record, lambda r: r["curve"][i]["layouts"])
    point, low, high = iqm_ci([scores])
    return {
        "iqm": point,
        "low": low,
        "high": high,
        "uav_transitions": max(r["curve"][i]["uav_transitions"] for r in runs),
        "train_seconds": max(r["curve"][i]["train_seconds"] for r in runs),
    }


def params_label(params: dict[str, Any]) -> str:
    """`` (k=v, ...)``: the parameters the study ran with (a file's and its ``-p`` overrides)."""
    if not params:
        return ""
    return " (" + ", ".join(f"{k}={v}" for k, v in sorted(params.items())) + ")"


def row(record: dict[str, Any], budgets: list[float]) -> dict[str, Any]:
    """One study's numbers (:func:`at_budget` at each budget, the circle centres, wall-clock)."""
    last = max(r["curve"][-1]["uav_transitions"] for r in record["runs"])
    return {
        "task": record["task"],
        "agent": record["agent"] + params_label(record.get("params") or {}),
        "seeds": [r["seed"] for r in record["runs"]],
        "budgets": {f"{b:g}": at_budget(record, b) for b in budgets},
        "circle": iqm(pair_scores(record, lambda r: r["circle"])),
        "last_transitions": last,
        "train_seconds": max(r["curve"][-1]["train_seconds"] for r in record["runs"]),
        "wall_seconds": float(record.get("wall_seconds", math.nan)),
        "command": record.get("command", "(not recorded)"),
    }


def cell(point: dict[str, Any] | None) -> str:
    """``IQM [low, high] at <UAV transitions>, <training s>`` (the CI left out where it is
    undefined), or a dash where no trained evaluation is within the budget."""
    if point is None:
        return "-"
    where = f" at {point['uav_transitions'] / 1e6:.2f}M, {point['train_seconds']:.0f} s"
    if not (np.isfinite(point["low"]) and np.isfinite(point["high"])):
        return f"{point['iqm']:.3f}{where}"
    return f"{point['iqm']:.3f} [{point['low']:.3f}, {point['high']:.3f}]{where}"


def lines(rows: list[dict[str, Any]], budgets: list[float]) -> list[str]:
    """The Markdown table and each row's command."""
    heads = [f"{b:.0e}".replace("e+0", "e") for b in budgets]
    out = [
        "| task | learner@config | seeds | " + " | ".join(heads) + " | circle centres | "
        "UAV transitions | training s / seed | whole command |",
        "|---" * (len(budgets) + 7) + "|",
    ]
    for r in rows:
        cells = " | ".join(cell(r["budgets"][f"{b:g}"]) for b in budgets)
        seeds = ",".join(str(s) for s in r["seeds"])
        out.append(
            f"| {r['task']} | {r['agent']} | {seeds} | {cells} | {r['circle']:.3f} | "
            f"{r['last_transitions']:,} | {r['train_seconds']:.0f} | {r['wall_seconds'] / 60:.1f} min |"
        )
    out += ["", "Commands:", ""]
    out += [f"- {r['task']}, {r['agent']}: `{r['command']}`" for r in rows]
    return out


def _budgets(text: str) -> list[float]:
    """``--budgets``: comma-separated positive numbers (UAV transitions), increasing."""
    return number_list(
        "--budgets",
        text,
        "comma-separated UAV transition counts > 0, increasing, e.g. 1e5,1e6,1e7",
        lambda v: all(math.isfinite(x) and x > 0 for x in v) and v == sorted(set(v)),
    )


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.learner_table", description=__doc__)
    ap.add_argument("studies", nargs="+", type=path_arg, help="learner_results --normalise JSON files")
    ap.add_argument("--budgets", default="1e5,1e6,1e7", help="UAV transitions (default 1e5,1e6,1e7)")
    ap.add_argument("--md", type=path_arg, default=None, help="write the page here (else stdout)")
    args = ap.parse_args(argv)
    budgets = _budgets(args.budgets)
    if args.md is not None and args.md.resolve() in {Path(p).resolve() for p in args.studies}:
        raise ConfigError("--md", str(args.md), "a file other than the studies read")
    rows = [row(read_study(p), budgets) for p in args.studies]  # every file read before writing
    command = "python -m uavrl.experiments.learner_table " + " ".join(
        argv if argv is not None else __import__("sys").argv[1:]
    )
    text = "\n".join(
        [
            "# Learners on the static tasks: normalised score at fixed budgets",
            "",
            f"Written by `{command}` from the studies' JSON files (no training).",
            "",
            "Each cell: the normalised score (0 = the UAVs hovering where deployed, 1 = the task's "
            "reference, the leaderboard's) of the study's last evaluation at or below that many UAV "
            "transitions per seed, IQM over (held-out layout, seed) pairs [95% stratified-bootstrap "
            "CI], at that evaluation's UAV transitions and training seconds (per seed, the most of "
            "the seeds); the circle centres on the same pairs; the training seconds per seed at the "
            "last evaluation and the whole command's wall-clock (evaluations included) on the "
            "machine and load the study's page states.",
            "",
            *lines(rows, budgets),
        ]
    )
    if args.md is None:
        print(text)
    else:
        atomic_write_text(args.md, text + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
