"""The leaderboard: every agent on every task, scored against the reference planner.

The parts, one concern a module (:mod:`uavrl.experiments.board`): the references and the plan
cache (:mod:`~uavrl.experiments.board.references`), the runs of a cell (:mod:`~.board.runs`),
the statistics (:mod:`~.board.scores`), the page (:mod:`~.board.page`). This module is the command
that joins them.

Scores: normalised score (coverage - hover) / (planner - hover) per (layout, seed); per task the
IQM with a 95% stratified-bootstrap CI over layouts x seeds (:mod:`uavrl.experiments.stats`), the
probability of improvement over the circle-centre baseline (``mec_hover``), the optimality gap
(rliable's: mean of max(0, 1 - score)) and the mean coverage gap to the planner.

Output: the run directory's ``report/`` (``leaderboard.md``, ``leaderboard/scores.json`` and
``leaderboard/marl_eval.json``, the raw-data layout marl-eval's ``data_process_pipeline`` reads);
the committed pages under ``docs/`` are written only when asked for (``docs=``, ``--docs``).

Agents are taken from the registry by name (``--agents``; default: every registered agent), so
agents added later appear without a change here; tasks from the task registry (default: the
core tasks plus every task registered later).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.experiments import plan_cache
from uavrl.experiments.agent_params import (
    AgentEntry,
    check_distinct_labels,
    check_params,
    command_name,
    parse_agent,
    with_params,
)
from uavrl.experiments.board import regen, sweep
from uavrl.experiments.board.export import marl_eval_export, page_command
from uavrl.experiments.board.held_reference import held_reference, layout_values
from uavrl.experiments.board.html import render_html
from uavrl.experiments.board.manifest import load_average, machine_sentence, runs_digest
from uavrl.experiments.board.page import (
    CERTIFIED_ROW,
    DYNAMIC_REFERENCE_ROWS,
    REFERENCE_ROWS,
    render_markdown,
    task_track,
)
from uavrl.experiments.board.page_files import page_lock, write_page
from uavrl.experiments.board.references import (
    docs_cache_path,
    dynamic_reference,
    hover_coverage,
    is_dynamic,
    planner_score,
    read_references,
    reference,
    reference_key,
    single_layout_sim,
    write_references,
)
from uavrl.experiments.board.reproduce import read_record, record_sentence
from uavrl.experiments.board.runs import cell_runs, layout_bound, learns, page_fault
from uavrl.experiments.board.scores import (
    absolute_summary,
    curve_summary,
    fresh_run_rows,
    fresh_summary,
    normalised,
    run_rows,
    summarize_task,
    tuned_pairs,
)
from uavrl.experiments.board.train_layouts import cell_layouts

from uavrl.core.errors import ConfigError
from uavrl.core.io import check_output_dir, strict_json
from uavrl.tasks.registry import TaskSpec, get_task, latest, standard_split
from uavrl.world.grid import FlightGrid

CORE_TASKS = ("paper", "paper-1500", "paper-rate", "paper-voice", "urban-voice", "generalize")
_BUILTIN_TASKS = (
    *CORE_TASKS,
    "paper-1level",
    "suburban-voice",
    "dense-urban-voice",
    "highrise-urban-voice",
)
REPORT_DIR = "report"
"""The folder of the run directory the page is written to unless ``docs`` is given."""
RUN_CACHE = "references.json"
"""The plan cache of a run directory (used unless ``docs`` is given)."""


def cpu_seconds() -> float:
    """CPU time (user + system, s) used so far by this process and by its child processes that
    have ended and been waited for (the local pool's workers and their evaluation workers; runs
    on Ray or Slurm are not counted)."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _committed_out(out: Path, docs: Path | None) -> str | None:
    """``out`` as the page's command names it when the runs are committed beside the page (a
    relative run directory inside ``docs``): a clone then re-renders the page from them."""
    if docs is None or out.is_absolute() or docs.is_absolute():
        return None
    try:
        out.relative_to(docs)
    except ValueError:
        return None
    return out.as_posix()


def clear_stale_writes(page_dir: Path) -> int:
    """Remove the temporary files a killed write of the report left (``.NAME.*.tmp`` beside the
    report's files; every file is written atomically, so each is old or new, never half
    written); the number removed. Only while no live writer of the page holds its lock
    (:func:`uavrl.experiments.board.page_files.page_lock`; 0 and nothing removed when one does):
    a writer's temporaries are its own until it ends."""
    removed = 0
    with page_lock(page_dir, wait=False) as held:
        for folder in (page_dir, page_dir / "leaderboard") if held else ():
            for p in folder.glob(".*.tmp") if folder.is_dir() else []:
                if p.name.startswith((".leaderboard", ".marl_eval", ".scores", ".standard", ".paper")):
                    p.unlink(missing_ok=True)
                    removed += 1
    return removed


def certified_bounds(
    task_specs: Sequence[TaskSpec], refs_of: dict[str, TaskRefs], docs: Path | None
) -> dict[str, float]:
    """Per task, the mean certified bound over the page's evaluation layouts, read from the bound
    cache (``<docs>/leaderboard/bounds.json``, the committed one without ``docs``; never computed
    here: ``uavrl headroom --bounds-only`` fills it); NaN where a layout has none. Without ``docs``
    the committed cache is the repository's (:data:`uavrl.experiments.plan_cache.COMMITTED_DOCS`,
    found from the package), never the current folder's."""
    from uavrl.experiments.board.certified import mean_certified_bound

    where = docs if docs is not None else plan_cache.COMMITTED_DOCS
    return {t.id: mean_certified_bound(t, list(refs_of[t.id].layouts), where) for t in task_specs}


def open_plan_cache(out: Path, docs: Path | None) -> tuple[dict[str, Any], Path]:
    """The plan cache to use and where to save it.

    With ``docs``: the committed cache under it. Without: the run directory's own cache, started
    from the repository's committed one (:data:`uavrl.experiments.plan_cache.COMMITTED_DOCS`,
    found from the package, never the current folder's; plans are deterministic, so reading it
    saves the planner's time; it is never written).
    """
    if docs is not None:
        path = docs_cache_path(docs)
        return read_references(path), path
    path = out / RUN_CACHE
    committed = read_references(docs_cache_path(plan_cache.COMMITTED_DOCS))
    return {**committed, **read_references(path)}, path


def save_plan_cache(path: Path, cache: dict[str, Any]) -> None:
    """Save the plan cache (atomically)."""
    write_references(path, cache)


def _default_tasks() -> list[str]:
    later = [name for name in latest() if name not in _BUILTIN_TASKS]
    return [*CORE_TASKS, *later]


def chosen_tasks(tasks: Sequence[str] | None, standard: bool) -> list[TaskSpec]:
    """The tasks a leaderboard run covers: those named (``all``: the newest version of every
    task), by default :func:`_default_tasks`; with ``standard`` and no task named (or ``all``),
    only the standard-track ones (a named paper-track task is refused later, by the split).
    An unknown name is a ConfigError before anything runs."""
    task_names = list(dict.fromkeys(tasks or _default_tasks()))
    group = not tasks or task_names == ["all"]
    if task_names == ["all"]:
        task_names = list(latest())
    specs = [get_task(t) for t in task_names]
    return [t for t in specs if t.track == "standard"] if standard and group else specs


def _default_agents() -> list[str]:
    """Every registered agent but those tuned for one task (``tuned_for``): name them to run them."""
    return [a for a in registry.available() if not getattr(registry.get(a), "tuned_for", None)]


@dataclasses.dataclass
class TaskRefs:
    """A task's evaluation layouts and its references per (layout, seed)."""

    layouts: list[int]
    refs: dict[int, dict[str, Any]]
    hover: dict[tuple[int, int], float]
    best: dict[tuple[int, int], float]
    dyn: dict[tuple[int, int], dict[str, Any]] | None
    held_by: dict[tuple[int, int], str] | None = None
    """Dynamic tasks: which shipped non-learning policy is score 1 on each (layout, seed)."""


def task_references(
    task: TaskSpec,
    layouts: list[int],
    cache: dict[str, Any],
    save: Any,
    seeds: Sequence[int] | None = None,
    stored: Path | None = plan_cache.COMMITTED_DOCS,
) -> TaskRefs:
    """The references of ``task`` on ``layouts`` and ``seeds`` (default: the task's; computed where
    the cache lacks them, a new plan raised from the bound cache under the docs folder ``stored``,
    :func:`uavrl.experiments.board.references.reference`; ``save`` is called after each one
    computed so a killed sweep keeps them, never for one read back)."""
    save = _when_changed(cache, save)
    refs = {}
    for layout in layouts:
        refs[layout] = reference(task, layout, cache, stored=stored)
        save()
        print(f"{task.id} layout {layout}: planner {refs[layout]['planner']:.3f}", flush=True)
    pairs = [(L, s) for L in layouts for s in dict.fromkeys(seeds or task.seeds)]
    if not is_dynamic(task):
        hover = {(L, s): hover_coverage(task, L, s) for L, s in pairs}
        best = {(L, s): planner_score(task, L, refs[L]) for L, s in pairs}
        return TaskRefs(layouts, refs, hover, best, None)
    dyn = {}  # references rolled out in the changing world (uavrl.replan)
    for L, s in pairs:
        dyn[(L, s)] = d = dynamic_reference(task, L, s, refs[L], cache)
        save()
        print(
            f"{task.id} layout {L} seed {s}: re-planning planner {d['planner']:.3f} "
            f"(static plan {d['planner_static']:.3f}, hover {d['hover']:.3f}; "
            f"{np.mean(d['replans']):.0f} re-plans, {np.mean(d['plan_seconds']):.1f} s planning)",
            flush=True,
        )
    hover = {p: dyn[p]["hover"] for p in pairs}
    best, held_by = {}, {}
    for p in pairs:  # score 1: the best shipped non-learning policy there (the held reference)
        best[p], held_by[p] = held_reference(layout_values(task, p[0], p[1], cache))
    return TaskRefs(layouts, refs, hover, best, dyn, held_by)


def fresh_best(task: TaskSpec, cache: dict[str, Any]) -> Any:
    """A fresh layout's score 1 read from the plan cache (the reference planner's plan, keyed by
    the layout as the published layouts' are; ``python -m uavrl.experiments.board.fresh_refs``
    computes them), None where it holds none or the task is dynamic (its score 1 is rolled out in
    the changing world): the page then shows that cell raw. Nothing is computed here."""
    grid = FlightGrid.from_config(task.config(0))
    dynamic = is_dynamic(task)

    def best(layout: int) -> float | None:
        entry = cache.get(reference_key(task, layout))
        if dynamic or entry is None or not plan_cache.fits(entry, grid):
            return None
        return planner_score(task, layout, entry)

    return best


def _when_changed(cache: dict[str, Any], save: Any) -> Any:
    """``save`` called only when ``cache`` gained or replaced an entry since the last call (the
    whole cache file is rewritten each time)."""
    last = dict(cache)

    def maybe() -> None:
        nonlocal last
        if cache.keys() != last.keys() or any(cache[k] is not last[k] for k in cache):
            save()
            last = dict(cache)

    return maybe


def reference_rows(task: TaskSpec, tr: TaskRefs) -> dict[str, list[dict[str, Any]]]:
    """The rows of the reference policies (planner, bound; on dynamic tasks the rolled-out
    planner and the static plan)."""
    out: dict[str, list[dict[str, Any]]] = {}
    pairs = list(tr.hover)
    if tr.dyn is not None:
        for ref in DYNAMIC_REFERENCE_ROWS:
            out[ref] = [
                _row(tr, L, s, tr.dyn[(L, s)][ref], tr.dyn[(L, s)]["episodes"][ref]) for L, s in pairs
            ]
        return out
    for ref in REFERENCE_ROWS if task.metric != "service_time" else ("planner",):
        rows = []
        for L, s in pairs:
            value = planner_score(task, L, tr.refs[L]) if ref == "planner" else tr.refs[L][ref]
            rows.append(_row(tr, L, s, value, [value]))
        out[ref] = rows
    return out


def _row(tr: TaskRefs, layout: int, seed: int, value: float, episodes: list[float]) -> dict[str, Any]:
    """A reference's row on (layout, seed) in the units of an agent's: its metric, per episode,
    and its normalised score."""
    best, hover = tr.best[(layout, seed)], tr.hover[(layout, seed)]
    return {
        "layout": layout,
        "seed": seed,
        "coverage": value,
        "episodes": episodes,
        "planner": best,
        "hover": hover,
        "score": normalised(value, hover, best),
    }


def certified_rows(task: TaskSpec, tr: TaskRefs, docs: Path | None) -> list[dict[str, Any]]:
    """The certified bound's rows (interference included; each layout's tightest sound entry of
    the bound cache, ``<docs>/leaderboard/bounds.json``, without ``docs`` the repository's
    committed one (:data:`uavrl.experiments.plan_cache.COMMITTED_DOCS`, never the current
    folder's); never computed here), one per (layout, seed) in the units of
    :func:`reference_rows`; [] on a dynamic or ``service_time`` task, or unless every layout of
    the cell has an entry."""
    from uavrl.experiments.board.certified import bounds_path, read_bounds, tightest_entry

    if tr.dyn is not None or task.metric == "service_time":
        return []
    cache = read_bounds(bounds_path(docs if docs is not None else plan_cache.COMMITTED_DOCS), warn=False)
    held = {L: tightest_entry(task, L, cache) for L in tr.layouts}
    if any(e is None for e in held.values()):
        return []
    values = {L: float(held[L]["coverage"]) for L in tr.layouts}  # type: ignore[index]
    return [_row(tr, L, s, values[L], [values[L]]) for L, s in tr.hover]


def _budget(
    task: TaskSpec, agent: AgentEntry, agent_episodes: dict[str, int], budget_steps: Sequence[int] | None
) -> tuple[str, tuple[int, ...]]:
    """(unit, points) of ``agent`` on ``task``: UAV transitions when ``budget_steps`` is given,
    else the task's episodes (or the agent's override, by label or name); non-learners play one
    episode."""
    if not learns(agent.name):
        return "episodes", (1,)
    for key in (agent.label, agent.name):
        if key in agent_episodes:
            return "episodes", (int(agent_episodes[key]),)
    if budget_steps:
        return "uav_steps", tuple(int(b) for b in budget_steps)
    return "episodes", (task.train_episodes,)


def log_budgets(top: int, per_decade: int = 2, decades: int = 2) -> tuple[int, ...]:
    """``per_decade`` points a decade on a log scale, over ``decades`` decades up to ``top``
    (e.g. 10^6, 2, 2: 10^4, 31623, 10^5, 316228, 10^6)."""
    n = per_decade * decades
    return tuple(sorted({int(round(top / 10 ** (k / per_decade))) for k in range(n + 1)}))


def _check_budget_steps(budget_steps: Sequence[int] | None) -> None:
    if budget_steps is None:
        return
    b = list(budget_steps)
    ok = bool(b) and all(isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 10**10 for x in b)
    if not ok or b != sorted(set(b)):
        raise ConfigError(
            "--budget-steps", b, "distinct ascending integers from 1 to 10^10 (UAV transitions)"
        )


def run_leaderboard(
    tasks: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    out: str | Path = "runs/leaderboard",
    docs: str | Path | None = None,
    layouts: int | None = None,
    resume: bool = False,
    sensitivity: bool = True,
    agent_episodes: dict[str, int] | None = None,
    sensitivity_tasks: Sequence[str] | None = None,
    budget_steps: Sequence[int] | None = None,
    agent_params: dict[str, dict[str, Any]] | None = None,
    jobs: int = 1,
    launcher: str = "local",
    address: str | None = None,
    cluster: str = "auto",
    standard: bool = False,
    fresh: int = 0,
    read_only: bool = False,
) -> dict[str, Any]:
    """Run the leaderboard; write the page and the marl-eval JSON to ``<out>/report/`` or, with
    ``docs``, to ``<docs>/leaderboard.md`` and ``<docs>/leaderboard/`` (the committed pages).

    ``budget_steps``: the budget points in UAV transitions (default: the task's episodes);
    ``agents``: registry names or ``name@file`` (a parameter file,
    :mod:`uavrl.experiments.agent_params`); ``agent_params``: hyperparameters per agent label or
    name (checked by the agent before any run); ``jobs``, ``launcher``, ``address``, ``cluster``:
    how the runs are launched (:func:`uavrl.experiments.launch.map_runs`; the results do not
    depend on it). ``sensitivity_tasks``: the tasks of the sensitivity table (default: every task).
    ``standard``: run every task on its standard split (:func:`uavrl.tasks.registry.standard_split`:
    trained on the training pool, a new layout every episode, evaluated on its held-out layouts,
    ``layouts`` of them, with its seeds); ``fresh``: with ``standard``, evaluate every run also on
    this many layouts drawn at run time (the fresh split; its seed is recorded in the result).
    ``read_only``: write the page from the stored runs only (refused when one is not finished).
    """
    t_start, cpu_start = time.perf_counter(), cpu_seconds()
    if not str(out) or (docs is not None and not str(docs)):
        raise ConfigError("--out" if not str(out) else "--docs", "", "a directory path")
    out = check_output_dir("--out", out)
    docs = check_output_dir("--docs", docs) if docs is not None else None
    task_specs = chosen_tasks(tasks, standard)
    if isinstance(fresh, bool) or not isinstance(fresh, int) or not 0 <= fresh <= 1000:
        raise ConfigError("--fresh", fresh, "an integer from 0 to 1000 (layouts)")
    if fresh and not standard:
        raise ConfigError("--fresh", fresh, "0 without --standard (the fresh split is the standard track's)")
    splits = {t.id: standard_split(t) for t in task_specs} if standard else {}  # paper track: refused
    fewest = min(len(splits[t.id].eval_layouts if standard else t.eval_layouts) for t in task_specs)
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
    entries = [parse_agent(a) for a in dict.fromkeys(agents or _default_agents())]
    check_distinct_labels(entries)
    agent_params = dict(agent_params or {})
    entries = with_params(entries, agent_params)
    agent_names = [e.label for e in entries]
    agent_episodes = dict(agent_episodes or {})
    for a, e in agent_episodes.items():
        if a not in agent_names:
            registry.get(a)
        if isinstance(e, bool) or not isinstance(e, int) or not 1 <= e <= 10**7:
            raise ConfigError(f"--agent-episodes {a}", e, "an integer from 1 to 10^7")
    _check_budget_steps(budget_steps)
    first = task_specs[0]
    check_params(entries, single_layout_sim(first, first.eval_layouts[0]))
    cache, cache_path = open_plan_cache(out, docs)
    refs_of: dict[str, TaskRefs] = {}
    specs = []
    scored: dict[str, tuple[list[int], Sequence[int]]] = {}  # per task: (evaluation layouts, seeds)
    for task in task_specs:
        split = splits.get(task.id)
        pool = split.eval_layouts if split else task.eval_layouts
        scored[task.id] = (list(pool[: layouts or len(pool)]), split.seeds if split else task.seeds)
        for e in entries:
            if (split or task.protocol == "per-episode") and layout_bound(e.name):
                print(f"{task.id}: {e.label} skipped (its state is tied to one deployment)", flush=True)
                continue
            unit, points = _budget(task, e, agent_episodes, budget_steps)
            specs += cell_runs(
                task, e.name, scored[task.id][0], unit, points, e.params, e.label, split, fresh
            )
    cells = {t: (len(chosen), len(set(seeds))) for t, (chosen, seeds) in scored.items()}
    if read_only:  # refused before the planner's references are computed or saved
        sweep.refuse_unfinished(specs, out)
    stored = docs if docs is not None else plan_cache.COMMITTED_DOCS  # the bound cache raising a new plan
    for task in task_specs:
        chosen, seeds = scored[task.id]
        refs_of[task.id] = task_references(
            task, chosen, cache, lambda: save_plan_cache(cache_path, cache), seeds, stored
        )
    if read_only:
        to_run_by_task: dict[str, int] = {}
    elif resume:
        to_run_by_task = sweep.unfinished_by_task(specs, out)
    else:
        to_run_by_task = dict(Counter(s.task for s in dict.fromkeys(specs)))
    to_run = sum(to_run_by_task.values())
    load_start = load_average()
    done = sweep.run(specs, out, jobs, launcher, address, cluster, resume, read_only=read_only)
    all_results: dict[str, dict[str, list[dict]]] = {t.id: {} for t in task_specs}
    budgets: dict[str, set[str]] = {}
    fresh_rows: dict[str, dict[str, list[dict]]] = {t.id: {} for t in task_specs}
    failed: dict[str, dict[str, list[str]]] = {}  # task -> label -> the reasons its runs failed
    for d in done:
        spec, tr = d["spec"], refs_of[d["spec"].task]
        if "failed" in d["result"]:
            failed.setdefault(spec.task, {}).setdefault(spec.label, []).append(str(d["result"]["failed"]))
            continue
        rows = run_rows(spec, d["result"], tr.best, tr.hover, d["manifest"])
        all_results[spec.task].setdefault(spec.label, []).extend(rows)
        if "fresh" in d["result"]:
            fresh_rows[spec.task].setdefault(spec.label, []).extend(
                fresh_run_rows(spec, d["result"], fresh_best(get_task(spec.task), cache))
            )
        unit = "episodes" if spec.unit == "episodes" else "UAV transitions"
        budgets.setdefault(spec.label, set()).add("/".join(f"{b:g}" for b in spec.budget) + f" {unit}")
    for task in task_specs:
        all_results[task.id].update(reference_rows(task, refs_of[task.id]))
        if rows := certified_rows(task, refs_of[task.id], docs):
            all_results[task.id][CERTIFIED_ROW] = rows
    sens = None
    if sensitivity:
        from uavrl.experiments.sensitivity import sensitivity_table

        sens = sensitivity_table(sens_specs, cache=cache)
        save_plan_cache(cache_path, cache)
    wall = time.perf_counter() - t_start
    if to_run:
        sweep.record_invocation(
            out,
            {
                "tasks": [t.id for t in task_specs],
                "runs_run": to_run,
                "runs_by_task": to_run_by_task,
                "wall_time_s": round(wall, 1),
                "cpu_s": round(cpu_seconds() - cpu_start, 1),
                "cpu_counts": "local" if launcher == "local" else "driver only",
                "load_start": load_start,
                "load_end": load_average(),
                "launcher": launcher,
                "jobs": jobs,
            },
        )
    summaries = {t: summarize_task(r) for t, r in all_results.items()}
    curves = {t: curve_summary(r) for t, r in all_results.items()}
    absolute = {t: absolute_summary(r) for t, r in all_results.items()}
    tuned = {t: tuned_pairs(r) for t, r in all_results.items()}
    fresh_of = {t: fresh_summary(r) for t, r in fresh_rows.items()}
    certified = certified_bounds(task_specs, refs_of, docs)
    seen = cell_layouts(done)
    manifests = [d["manifest"] for d in done]
    digest = runs_digest(d["manifest"].get("result_sha256", "") for d in done)
    command = page_command(
        task_specs,
        [command_name(e) for e in entries],  # a file not shipped by its path, so it is found again
        layouts,
        sensitivity,
        agent_episodes,
        sensitivity_tasks,
        budget_steps=budget_steps,
        agent_params={k: v for k, v in agent_params.items()},
        docs=docs is not None,
        standard=standard,
        fresh=fresh,
        out=_committed_out(out, docs),
    )
    provenance = {
        "wall_time_s": None if read_only else wall,
        "read_only": read_only,
        "invocations": sweep.invocations_sentence(sweep.read_invocations(out), [t.id for t in task_specs]),
        "machine": machine_sentence(manifests),
        "runs": len(done),
        "runs_digest": digest,
        "resume": resume,
        "launcher": launcher,
        "jobs": jobs,
        "standard": standard,
    }
    if failed:
        provenance["failed"] = failed
    if read_record(out):  # the stored runs re-run on later code (uavrl.experiments.board.reproduce)
        provenance["reproduced"] = record_sentence(read_record(out))
    if timings := regen.read_record(out):  # a task's row set regenerated from scratch, timed
        own = sum(float((d["manifest"].get("timing") or {}).get("wall_time_s", 0.0)) for d in done)
        provenance["regenerated"] = regen.record_sentence(timings, own, len(done))
    md = render_markdown(
        task_specs,
        agent_names,
        summaries,
        {t: tr.refs for t, tr in refs_of.items()},
        sens,
        budgets,
        tuned,
        command,
        curves=curves,
        absolute=absolute,
        provenance=provenance,
        cells=cells,
        fresh=fresh_of,
        certified=certified,
        seen=seen,
    )
    page_dir = docs if docs is not None else out / REPORT_DIR
    (page_dir / "leaderboard").mkdir(parents=True, exist_ok=True)
    clear_stale_writes(page_dir)
    files = {"leaderboard.md": md}  # written as one set (uavrl.experiments.board.page_files)
    for track in dict.fromkeys(task_track(t) for t in task_specs):  # one page per track
        chosen = [t for t in task_specs if task_track(t) == track]
        track_md = render_markdown(
            chosen,
            agent_names,
            summaries,
            {t.id: refs_of[t.id].refs for t in chosen},
            None,
            budgets,
            tuned,
            command,
            curves=curves,
            absolute=absolute,
            provenance=provenance,
            title=f"Leaderboard: the {track} track",
            cells=cells,
            fresh=fresh_of,
            certified=certified,
            seen=seen,
        )
        files[f"leaderboard/{track}.md"] = track_md
    files["leaderboard.html"] = render_html(
        task_specs, agent_names, summaries, absolute, curves, command, provenance, seen=seen
    )
    files["leaderboard/marl_eval.json"] = strict_json(marl_eval_export(all_results), indent=1)
    files["leaderboard/scores.json"] = strict_json(
        {
            "summaries": summaries,
            "curves": curves,
            "absolute": absolute,
            "tuned_vs_untuned": tuned,
            "fresh_split": fresh_of,
            "certified_bound": certified,
            "training_layouts": seen,
            "cells": {t: {"layouts": n, "seeds": k} for t, (n, k) in cells.items()},
            "provenance": provenance,
            "command": command,
            "tasks": [t.metadata() for t in task_specs],
        },
        indent=1,
    )
    write_page(page_dir, files, digest, fault=page_fault)
    print(f"page written to {page_dir / 'leaderboard.md'}", flush=True)
    return {
        "summaries": summaries,
        "curves": curves,
        "absolute": absolute,
        "wall_time_s": wall,
        "results": all_results,
        "page": page_dir,
        "runs_digest": digest,
    }
