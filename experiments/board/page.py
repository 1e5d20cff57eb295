"""The leaderboard page in Markdown: the scores, the sample-efficiency table, the absolute metric,
the tasks' headroom, the provenance (runs digest, the command, the machine measured)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.agents.tracks import track_of
from uavrl.experiments.board.runs import learns
from uavrl.experiments.board.scores import BASELINE
from uavrl.experiments.board.train_layouts import seen_text

from uavrl.tasks.registry import TaskSpec

AUTHORITATIVE_PAGE = "`leaderboard.md`"
AUTHORITATIVE = (
    "This generated page is the authoritative leaderboard; a page per track sits in `leaderboard/` "
    "beside it, with `leaderboard.html` (sortable tables, curves). Pages under `docs/studies/` are "
    "studies written by their commands; `docs/studies/archive/` holds hand-written historical "
    "records, not authoritative."
)
REFERENCE_ROWS = ("planner", "bound")
"""The reference rows of a static task read from its plans: the best placement known (score 1) and
the interference-free bound."""
CERTIFIED_ROW = "certified"
"""The certified bound's row (interference included, read from the bound cache), beside ``bound``."""
DYNAMIC_REFERENCE_ROWS = ("planner", "planner_static")
"""The reference rows of a dynamic task: the re-planning reference (score 1) and the static plan of
the first state flown and hovered, both rolled out in the dynamic world (:mod:`uavrl.replan`)."""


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


def agent_track(name: str) -> str:
    """The track an agent declares (:func:`uavrl.agents.tracks.track_of`: ``learning`` unless its
    class says ``planning``; ``reference`` for the reference rows)."""
    if name in REFERENCE_ROWS or name in DYNAMIC_REFERENCE_ROWS or name == CERTIFIED_ROW:
        return "reference"
    base = name.partition("@")[0]  # an agent with a parameter file: its agent's track
    if base not in registry.available():
        return "undeclared"
    return track_of(registry.get(base)).value


def task_track(task: TaskSpec) -> str:
    """The track of a task (its ``track`` field; where it has none: ``paper`` for the per-layout
    protocol, ``standard`` for training on a pool and evaluating on held-out layouts)."""
    track = getattr(task, "track", None)
    return str(track) if track else ("paper" if task.protocol == "per-layout" else "standard")


def _steps_label(budget: int, unit: str) -> str:
    exp = np.log10(budget) if budget > 0 else 0
    text = f"10^{exp:.0f}" if budget > 0 and abs(exp - round(exp)) < 1e-9 else f"{budget:,}"
    return text + (" ep." if unit == "episodes" else "")


HEADROOM_FILE = Path(__file__).resolve().parents[2] / "docs" / "headroom.json"
"""The headroom ``uavrl headroom`` measured (committed), read where it is there."""


def measured_headroom(path: Path = HEADROOM_FILE, split: str = "eval") -> dict[str, dict[str, Any]]:
    """Per task id, the verdict of ``uavrl headroom`` ({} when the file is absent or unreadable): on
    each task's own evaluation layouts (``split="eval"``) or on its standard split's held-out layouts
    (``"standard"``: the section ``uavrl headroom --split standard`` writes)."""
    from uavrl.core.errors import UavrlError
    from uavrl.core.loaders import read_json

    try:
        data = read_json(path, "headroom file", dict)
    except (OSError, ValueError, UavrlError):
        return {}
    if split == "standard":
        data = data.get("standard") if isinstance(data.get("standard"), dict) else {}
    entries = list(data.get("static") or [])
    dynamic = data.get("dynamic") or []
    if isinstance(dynamic, dict):  # task -> its measurement
        entries += [{"task": t, **h} for t, h in dynamic.items() if isinstance(h, dict)]
    else:
        entries += list(dynamic)
    out = {}
    for entry in entries:
        if isinstance(entry, dict) and isinstance(entry.get("verdict"), dict) and "task" in entry:
            out[str(entry["task"])] = entry["verdict"]
    return out


def _measured(verdict: dict[str, Any] | None) -> str:
    if not verdict:
        return "not measured"
    # a dynamic task's score 1 is its held reference
    from uavrl.experiments.board.headroom import at_ci
    from uavrl.experiments.board.rule_ci import fmt_ci

    keys = [k for k in ("planner_minus_hover", "held_minus_hover") if k in verdict][:1]
    keys += [k for k in ("planner_minus_best_baseline", "held_minus_best_baseline") if k in verdict][:1]
    ci = verdict.get("ci") if isinstance(verdict.get("ci"), dict) else {}
    ranked = "meets the rule" if verdict.get("ranked") else "fails: " + ", ".join(verdict.get("fails") or [])
    if verdict.get("at_ci"):  # the rule's 95% CI form (docs/headroom.md), beside the means' verdict
        ranked += f"; at the 95% CI: {at_ci(verdict)}"
    nums = ", ".join(
        _fmt(verdict[k], 3) + (f" {fmt_ci(ci.get(k))}" if fmt_ci(ci.get(k)) else "")
        for k in keys
        if isinstance(verdict[k], (int, float))
    )
    return f"{nums} ({ranked})" if nums else ranked


def _certified(value: float | None) -> str:
    """A task's certified bound (coverage), or "not computed" where no bound is cached for every
    one of its layouts."""
    return _fmt(value, 3) if isinstance(value, (int, float)) and np.isfinite(value) else "not computed"


def _to_optimum(certified: float | None, refs: dict[int, dict[str, Any]]) -> str:
    """The mean certified bound minus the mean coverage of score 1 (the cached plans) over the same
    layouts: how far the best placement known can be from the optimum; "n/a" without a bound."""
    plans = [float(r["planner"]) for r in refs.values() if isinstance(r.get("planner"), (int, float))]
    if (
        not plans
        or len(plans) < len(refs)
        or not isinstance(certified, (int, float))
        or not np.isfinite(certified)
    ):
        return "n/a"
    return _fmt(float(certified) - float(np.mean(plans)), 3)


def _headroom(task: TaskSpec, s: dict[str, dict[str, float]]) -> tuple[str, str, str]:
    """(planner - hover, planner - best non-learning agent, bound) in the metric's units."""
    planner = s.get("planner")
    if planner is None:
        return "n/a", "n/a", "n/a"
    hover = planner.get("headroom")
    base = [v["coverage_iqm"] for a, v in s.items() if a in registry.available() and not learns(a)]
    gap_base = _fmt(planner["coverage_iqm"] - max(base), 3) if base else "n/a"
    bound = getattr(task, "certified_bound", None) or s.get("bound", {}).get("coverage_iqm")
    return (_fmt(hover, 3) if hover is not None else "n/a"), gap_base, _fmt(bound, 3) if bound else "n/a"


def render_markdown(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    summaries: dict[str, dict[str, dict[str, float]]],
    refs_of: dict[str, dict[int, dict]],
    sens: str | None,
    budgets: dict[str, set[str]] | None,
    tuned: dict[str, dict[str, dict[str, Any]]] | None,
    command: str,
    curves: dict[str, dict[str, list[dict[str, Any]]]] | None = None,
    absolute: dict[str, dict[str, dict[str, float]]] | None = None,
    provenance: dict[str, Any] | None = None,
    title: str = "Leaderboard",
    cells: dict[str, tuple[int, int]] | None = None,
    fresh: dict[str, dict[str, dict[str, Any]]] | None = None,
    certified: dict[str, float] | None = None,
    seen: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> str:
    """The leaderboard page. Everything above ``## Provenance`` depends on the runs' results
    alone (the same for any launcher and after any resume; a fresh split is drawn at run time, so
    its section is the same after a resume, not after a new run); wall-clock and machine are below
    it. ``cells``: per task, (evaluation layouts, seeds) of a cell (default: the task's);
    ``fresh``: per task and agent, the fresh split's summary (:func:`.scores.fresh_summary`);
    ``certified``: per task, the mean certified bound over the page's layouts (NaN: not computed);
    ``seen``: per task and agent, the training layouts its runs saw (:func:`.train_layouts.cell_layouts`)."""
    prov = provenance or {}
    cell_sizes = dict(cells or {})
    budget_text = "; ".join(f"{a} {', '.join(sorted(b))}" for a, b in sorted((budgets or {}).items()))
    n_layouts = {t.id: len(refs_of[t.id]) for t in task_specs}
    cols = [*agent_names, *REFERENCE_ROWS, CERTIFIED_ROW]
    if any(summaries[t.id].get("planner_static") for t in task_specs):
        cols.append("planner_static")
    lines = [
        f"# {title}",
        "",
        AUTHORITATIVE if title == "Leaderboard" else f"One track of the leaderboard ({AUTHORITATIVE_PAGE}).",
        "",
        f"Generated by `{command}` from {prov.get('runs', 0)} stored runs (runs digest "
        f"`{prov.get('runs_digest', '')}`: SHA-256 over the runs' result hashes, each in its "
        "`manifest.json`); add `--resume` to read finished runs back"
        + (
            " (the runs are committed in that `--out` directory: `--read-only --resume` re-renders "
            "this page from them, training nothing)"
            if " --out docs/" in command
            else ""
        )
        + ". Wall-clock and the machine measured during the runs: see Provenance at the end.",
        "",
        f"Tasks on this page ({len(task_specs)}, by track): "
        + "; ".join(
            f"{track}: " + ", ".join(f"`{t.id}`" for t in task_specs if task_track(t) == track)
            for track in dict.fromkeys(task_track(t) for t in task_specs)
        )
        + ". A task that is not named here has no row on this page.",
        "",
        "**Score**: the task's metric normalised, 0 = the UAVs hovering where they were deployed, 1 = the "
        "best placement known: the reference planner's (`uavrl.tasks.planner`: coordinate ascent from "
        "the circle centres with restarts, never below them), raised to any placement the certified "
        "bound's search stored that covers more (`uavrl headroom --raise-references`, "
        "`docs/tracks.md`); IQM over evaluation layouts x seeds with a 95% two-level bootstrap CI (the "
        "layouts resampled, then each drawn layout's seeds: a baseline's seeds of one layout are not "
        "independent; `scores.json` keeps the CI of the runs resampled as if independent as "
        "`low_runs` / `high_runs`). "
        "Two upper bounds in the same units, and which is which: `bound` is the interference-free "
        "bound (each UAV alone with its cluster, so it ignores the UAVs' interference: it is above 1 "
        "where the planner is short of the optimum and also where interference keeps every placement "
        "below it); `certified` is the certified bound of the joint placement problem, interference "
        "included (`uavrl.experiments.board.certified`, read from `docs/leaderboard/bounds.json`, "
        "each layout's tightest sound entry), shown only where every layout of the cell has one "
        "cached. Both bound the best placement from above; `certified` is the one that states how "
        "far score 1 can be from the optimum (at most `certified` - 1), `bound` - 1 adds what "
        "interference makes unreachable. The metric is the final coverage, "
        "except `service_time` tasks (mean served fraction per UAV over the horizon). On the dynamic "
        "tasks (the world changes during the episode) the references are rolled out in that world "
        "with the agents' evaluation seeds: 1 = the held reference, the best on each layout and "
        "seed of the shipped non-learning policies played there (the re-planning planner of "
        "`uavrl.tasks.replan`, the static plan, the circle centres, greedy, random walk; "
        "`uavrl.experiments.board.held_reference`), 0 = hovering at the deployment; `planner` is "
        "the re-planner's own score (at most 1) and `planner_static` the first state's plan flown "
        "and hovered, never re-planned. **Budgets** (training, per run, from scratch, "
        + (
            "on the standard split's training pool, a new layout every episode, scored on its held-out "
            "layouts; "
            if prov.get("standard")
            else "on each held-out layout for `per-layout` tasks or on the training pool for "
            "`per-episode` tasks; "
        )
        + "non-learning agents play 1 episode; one UAV transition is one UAV's step, a joint step of "
        f"N UAVs is N transitions): {budget_text}. "
        + ", ".join(sorted({f"{t.eval_episodes} greedy evaluation episodes" for t in task_specs}))
        + " per run and budget point."
        + tuning_budgets(agent_names),
        "",
        "| task | track | layouts x seeds | " + " | ".join(cols) + " |",
        "|---|---|---|" + "---|" * len(cols),
    ]
    failed = prov.get("failed") or {}
    for t in task_specs:
        s = summaries[t.id]
        cells = [
            _cell(s.get(a)) if a in s or a not in failed.get(t.id, {}) else "failed (below)" for a in cols
        ]
        n_seeds = cell_sizes.get(t.id, (0, len(set(t.seeds))))[1]
        lines.append(
            f"| `{t.id}` | {task_track(t)} | {n_layouts[t.id]} x {n_seeds} | " + " | ".join(cells) + " |"
        )
    lines += _failed(task_specs, failed)
    lines += _sample_efficiency(task_specs, curves or {})
    lines += _absolute(task_specs, absolute or {})
    lines += _fresh(task_specs, summaries, fresh or {})
    lines += [
        "",
        "## Coverage, optimality gap and probability of improvement",
        "",
        "Per task and agent: IQM of the final coverage (fraction of the discovered UEs served), the "
        "optimality gap (rliable's: mean of max(0, 1 - score)), the mean coverage gap to the "
        f"planner, and P(agent > `{BASELINE}`) on the normalised score with its 95% CI; the agent's "
        "declared track (`learning`: handed observations only, its evaluation worlds in a worker "
        "process; `planning`: handed the simulator). `training layouts seen`: how many layouts a "
        "run's training played (the range over the cell's runs, of its training pool), from each "
        "run's stored result (`train_layouts_seen`, and where it came from: `batch copies`, what a "
        "batched learner trained on, or `lone view`; older runs recorded the lone view's layouts "
        "only, which a batched learner never trains on, and the cell says so); `trained on a "
        "scored layout`: any of them among the layouts the run was scored on (its manifest's "
        "held-out layouts and its fresh layouts).",
        "",
        "| task | agent | track | coverage (IQM) | optimality gap | coverage gap to planner | "
        "P(> mec_hover) | runs | training layouts seen | trained on a scored layout |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in task_specs:
        for a in cols:
            s = summaries[t.id].get(a)
            if s is None:
                refs = (*REFERENCE_ROWS, CERTIFIED_ROW, "planner_static")
                why = "not a reference of this task" if a in refs else ""
                why = "its runs failed, see above" if a in failed.get(t.id, {}) else why
                lines.append(f"| `{t.id}` | {a} | | n/a ({why or 'cannot run this task'}) | | | | 0 | | |")
                continue
            poi = (
                f"{_fmt(s['poi'])} [{_fmt(s['poi_low'])}, {_fmt(s['poi_high'])}]"
                if np.isfinite(s["poi"])
                else ""
            )
            trained, scored = seen_text((seen or {}).get(t.id, {}).get(a))
            lines.append(
                f"| `{t.id}` | {a} | {agent_track(a)} | {_fmt(s['coverage_iqm'], 3)} | "
                f"{_fmt(s['optimality_gap'])} | {_fmt(s['coverage_gap'], 3)} | {poi} | {s['runs']} | "
                f"{trained} | {scored} |"
            )
    lines += _tuned(task_specs, tuned or {})
    lines += [
        "",
        "## The tasks",
        "",
        "Headroom in the metric's units: the IQM coverage of score 1 (the best placement known) minus "
        "hovering's, minus the best non-learning agent's on this page, and the interference-free bound "
        "(a task's `certified_bound` where it states one); `certified bound`: the mean over the page's "
        "layouts of the certified upper bound on the coverage of the joint placement problem, "
        "interference included (`uavrl.experiments.board.certified`, read from "
        "`docs/leaderboard/bounds.json`), where one is cached for every layout, and `certified - "
        "planner` how far score 1 can be from the optimum there (the interference-free bound is "
        "never the tighter: it leaves the UAVs' interference out). Beside them the headroom rule as "
        + (
            "`uavrl headroom --split standard` measured it on the standard split's held-out layouts "
            "(the layouts this page scores; `docs/headroom.md`)"
            if prov.get("standard")
            else "`uavrl headroom` measured it over the task's evaluation layouts (`docs/headroom.md`)"
        )
        + " and whether the task meets the rule for a ranked task. `task's protocol`: how the task "
        "itself trains (`per-layout`: on each evaluation layout); a `--standard` page trains every "
        "task on its split's pool instead (**Budgets** above).",
        "",
        "| task | spec hash | track | task's protocol | planner - hover | planner - best baseline "
        "| interference-free bound | certified bound | certified - planner "
        "| measured by `uavrl headroom` (planner - hover, planner - best [95% CI]) | altitude "
        "| description |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    measured = measured_headroom(split="standard" if prov.get("standard") else "eval")
    for t in task_specs:
        levels = sorted({z for r in refs_of[t.id].values() for z in r.get("levels_used", [])})
        alt = f"{t.altitude} (planner uses levels {levels})"
        if t.one_level:
            alt += f"; one-level variant `{t.one_level}`"
        head, base, bound = _headroom(t, summaries[t.id])
        lines.append(
            f"| `{t.id}` | `{t.spec_hash()}` | {task_track(t)} | {t.protocol} | {head} | {base} | "
            f"{bound} | {_certified((certified or {}).get(t.id))} | "
            f"{_to_optimum((certified or {}).get(t.id), refs_of[t.id])} | {_measured(measured.get(t.id))} | "
            f"{alt} | {t.description} |"
        )
    if sens:
        lines += ["", sens]
    lines += [
        "",
        "Raw scores in the layout marl-eval reads: `leaderboard/marl_eval.json` beside this page; "
        "every run's spec, result and manifest in its directory under the run directory's `runs/`.",
        "",
        "## Provenance",
        "",
        _invocation(prov)
        + (f" {prov['invocations']}" if prov.get("invocations") else "")
        + " Runs measured on: "
        f"{prov.get('machine', 'unknown')}. Sum of the runs' own wall-clock per agent (s): "
        + ", ".join(
            f"{a} {sum((summaries[t.id].get(a) or {}).get('wall_time_s', 0.0) for t in task_specs):.0f}"
            for a in agent_names
        )
        + ". "
        + _regeneration(task_specs, agent_names, summaries, refs_of)
        + (f" {prov['reproduced']}" if prov.get("reproduced") else "")
        + (f" {prov['regenerated']}" if prov.get("regenerated") else ""),
        "",
    ]
    return "\n".join(lines)


def _failed(task_specs: Sequence[TaskSpec], failed: dict[str, dict[str, list[str]]]) -> list[str]:
    """The cells whose runs failed (a learner that refused the task), each with its reason."""
    rows = [(t, a, r) for t in task_specs for a, r in failed.get(t.id, {}).items()]
    if not rows:
        return []
    out = ["", "Cells without a score (the agent refused the task; its runs are stored with the reason):", ""]
    for t, a, reasons in rows:
        why = "; ".join(dict.fromkeys(reasons))
        out.append(f"- `{t.id}` {a}: {len(reasons)} run(s) failed: {why}")
    return out


def _invocation(prov: dict[str, Any]) -> str:
    """The sentence on the invocation that wrote the page (none of its timing when it only
    rendered stored runs, so a re-rendered page is byte for byte the same)."""
    if prov.get("read_only") or prov.get("wall_time_s") is None:
        return "Rendered from the stored runs alone (`--read-only`): this invocation ran nothing."
    text = f"Wall-clock of this invocation: {float(prov['wall_time_s']) / 60:.1f} min"
    if prov.get("resume"):
        text += " (with `--resume`: finished runs read back cost nothing in it)"
    return text + f"; launcher `{prov.get('launcher', 'local')}`, {prov.get('jobs', 1)} job(s)."


def _regeneration(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    summaries: dict[str, dict[str, dict[str, float]]],
    refs_of: dict[str, dict[int, dict]],
) -> str:
    """What regenerating the page from nothing costs on the machine that ran it: the runs' own
    wall-clock summed, and the planner's (the references, from their cache entries)."""
    runs = sum(
        (summaries[t.id].get(a) or {}).get("wall_time_s", 0.0) for t in task_specs for a in agent_names
    )
    plans = [r.get("seconds") for t in task_specs for r in refs_of[t.id].values()]
    known = [float(x) for x in plans if isinstance(x, (int, float))]
    text = f"Regenerating every run from nothing: {runs / 60:.1f} min of the runs' own wall-clock"
    text += " one after another"
    if known:
        text += f", plus {sum(known) / 60:.1f} min of the planner's for the {len(known)} references"
        if len(known) < len(plans):
            text += f" that record it ({len(plans) - len(known)} do not)"
    return text + "."


def _sample_efficiency(task_specs: Sequence[TaskSpec], curves: dict[str, dict[str, list[dict]]]) -> list[str]:
    """A table per task with the budget points as columns (agents with more than one point)."""
    out: list[str] = []
    for t in task_specs:
        rows = {a: c for a, c in curves.get(t.id, {}).items() if len(c) > 1}
        if not rows:
            continue
        if not out:
            out += [
                "",
                "## Sample efficiency",
                "",
                "Normalised score IQM [95% CI] over the runs at each budget point (UAV transitions "
                "of the recorded training episodes; a batched learner's last rollout before a point "
                "also trained on its unfinished episodes' steps and on up to B - 1 finished episodes "
                "recorded after it, see `uavrl.agents.base`; the mean joint steps in the last "
                "column's runs are in `scores.json`).",
            ]
        budgets = sorted({(p["budget"], p["unit"]) for c in rows.values() for p in c})
        out += ["", f"`{t.id}`:", ""]
        out.append("| agent | " + " | ".join(_steps_label(b, u) for b, u in budgets) + " |")
        out.append("|---|" + "---|" * len(budgets))
        for a, c in rows.items():
            at = {(p["budget"], p["unit"]): p for p in c}
            out.append(f"| {a} | " + " | ".join(_cell(at.get(b)) for b in budgets) + " |")
    return out


def _absolute(task_specs: Sequence[TaskSpec], absolute: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    """The absolute metric: each run's best budget point evaluated again with more episodes."""
    cells = [(t, a, v) for t in task_specs for a, v in absolute.get(t.id, {}).items()]
    if not cells:
        return []
    out = [
        "",
        "## Absolute metric",
        "",
        "marl-eval's absolute metric: each run's best budget point (by its mean metric there) "
        "evaluated again with ten times the evaluation episodes; normalised score IQM [95% CI].",
        "",
        "| task | agent | absolute score | runs | episodes per run |",
        "|---|---|---|---|---|",
    ]
    out += [f"| `{t.id}` | {a} | {_cell(v)} | {v['runs']} | {v['episodes']} |" for t, a, v in cells]
    return out


def _tuned(task_specs: Sequence[TaskSpec], tuned: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    pairs = [(t, a, p) for t in task_specs for a, p in tuned.get(t.id, {}).items()]
    if not pairs:
        return []
    out = [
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
        out.append(f"| `{t.id}` | {a} | {p['untuned']} | {_fmt(p['mean'])}{ci} | {p['wins']} of {p['n']} |")
    return out


def _fresh(
    task_specs: Sequence[TaskSpec],
    summaries: dict[str, dict[str, dict[str, float]]],
    fresh: dict[str, dict[str, dict[str, Any]]],
) -> list[str]:
    """The fresh split beside the published one: the metric's IQM (raw) on each, and the
    normalised score where every fresh layout of the cell has its reference plan (else "raw")."""
    cells = [(t, a, v) for t in task_specs for a, v in fresh.get(t.id, {}).items()]
    if not cells:
        return []
    out = [
        "",
        "## Fresh split",
        "",
        "Each run evaluated again, after its last budget point, on layouts drawn at run time from a "
        "seed chosen where the evaluation runs (the evaluation worker for a learning-track agent) and "
        "recorded in the run's result, none of them a training or published layout. The metric's IQM "
        "[95% CI] over runs x fresh layouts (raw), beside the same agent's on the published held-out "
        "split; an agent tuned to the published layouts shows a gap. The normalised score (0 = "
        "hovering, 1 = the reference planner on that fresh layout, as on the published split) is "
        "shown only for a cell whose every fresh layout has its plan in the plan cache (`python -m "
        "uavrl.experiments.board.fresh_refs` plans them; never for a dynamic task, whose score 1 is "
        "rolled out in the changing world); a cell with any layout unplanned says `raw` and how many "
        "of its layouts are planned, never a score over some of them.",
        "",
        "| task | agent | published split (IQM) | fresh split (IQM [95% CI]) | published - fresh "
        "| hovering on the fresh layouts (mean) | runs x layouts | split seeds "
        "| published score (IQM) | fresh score (IQM [95% CI]) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    normalised: dict[str, int] = {}
    for t, a, v in cells:
        summary = summaries.get(t.id, {}).get(a) or {}
        pub = summary.get("coverage_iqm", float("nan"))
        gap = pub - v["iqm"] if np.isfinite(pub) and np.isfinite(v["iqm"]) else float("nan")
        ci = f" [{_fmt(v['low'], 3)}, {_fmt(v['high'], 3)}]" if np.isfinite(v["low"]) else ""
        if v.get("normalised"):
            normalised[t.id] = normalised.get(t.id, 0) + 1
            low, high = v["score_low"], v["score_high"]
            score = _fmt(v["score_iqm"]) + (f" [{_fmt(low)}, {_fmt(high)}]" if np.isfinite(low) else "")
        else:
            score = f"raw ({v.get('planned', 0)} of {v['runs']} layouts planned)"
        out.append(
            f"| `{t.id}` | {a} | {_fmt(pub, 3)} | {_fmt(v['iqm'], 3)}{ci} | {_fmt(gap, 3)} | "
            f"{_fmt(v['hover_mean'], 3)} | {v['runs']} | {len(v['split_seeds'])} | "
            f"{_fmt(summary.get('iqm', float('nan')))} | {score} |"
        )
    n_cells = {t.id: sum(1 for c in cells if c[0].id == t.id) for t in task_specs}
    full = [t for t in n_cells if n_cells[t] and normalised.get(t) == n_cells[t]]
    part = [t for t in n_cells if 0 < normalised.get(t, 0) < n_cells[t]]
    if not normalised:
        return [*out, "", f"Normalised fresh cells: 0 of {len(cells)}: every cell is raw coverage only."]
    out += [
        "",
        f"Normalised fresh cells: {sum(normalised.values())} of {len(cells)}"
        + (f"; every cell of {', '.join(f'`{t}`' for t in full)}" if full else "")
        + (f"; some cells of {', '.join(f'`{t}`' for t in part)}" if part else "")
        + ". Every other cell is raw coverage only.",
    ]
    return out
