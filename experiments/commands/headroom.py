"""``uavrl headroom``: each task's measured headroom (planner vs hover and the non-learning
baselines, targets per layout, whether the radio binds) and the dynamic tasks' held reference."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import int_at_least, path_arg

NAME = "headroom"
HELP = "each task's headroom over the non-learning baselines; write docs/headroom.md"

COMMAND = "uavrl headroom"


def add_parser(sub: Any) -> None:
    """Add ``headroom`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Per evaluation layout: the planner, hovering, the circle centres, greedy and "
        "random moves, the targets, and the circle centres at the task's threshold and at 1 bit/s; "
        "on the dynamic tasks, every shipped non-learning policy played in the world and the held "
        "reference (the best of them). Writes <out>/headroom.md and <out>/headroom.json.",
    )
    p.add_argument("--tasks", nargs="+", default=None, help="task ids (default: every task)")
    p.add_argument("--all", action="store_true", help="every evaluation layout (default: those cached)")
    p.add_argument(
        "--first",
        type=int_at_least(0, "--first"),
        default=0,
        help="also measure the first K evaluation layouts, cached or not (K at most the layouts"
        " a chosen task has)",
    )
    p.add_argument(
        "--layouts",
        nargs="+",
        type=int_at_least(0, "--layouts", 2**31 - 1),
        default=None,
        metavar="L",
        help="also measure these evaluation layouts (of the --split measured), cached or not;"
        " with --bounds-only, bound only these",
    )
    p.add_argument(
        "--bounds-only",
        action="store_true",
        help="only the certified bound of every evaluation layout of the static tasks (cached in"
        " <docs>/leaderboard/bounds.json; with --split standard, of every held-out layout of the"
        " standard split), printed beside the planner; no table is written",
    )
    p.add_argument(
        "--no-bounds",
        action="store_true",
        help="search for no certified bound (60-200 s a layout with a core to itself): read each"
        " layout's where cached, as --split standard always does; the rule needs none",
    )
    p.add_argument(
        "--raise-references",
        action="store_true",
        help="only raise every cached plan of the static tasks to the best placement a search stored"
        " for its layout in <docs>/leaderboard/bounds.json (re-scored by the simulator), print the"
        " raised layouts and update <docs>/leaderboard/reference_floors.json (the dynamic tasks' held"
        " references too, read from the plan cache); no table is written",
    )
    p.add_argument(
        "--tables-only",
        action="store_true",
        help="measure nothing: recompute every verdict of <out>/headroom.json from its stored rows"
        " (the margins' CIs with it) and write headroom.md and headroom.json again",
    )
    p.add_argument(
        "--lookahead",
        action="store_true",
        help="also play the look-ahead reference on the dynamic tasks (uavrl.tasks.lookahead; "
        "cached in the plan cache)",
    )
    p.add_argument(
        "--split",
        choices=("eval", "standard"),
        default="eval",
        help="the layouts measured: each task's own evaluation layouts (eval, the default), or the"
        " held-out evaluation layouts of the standard split the standard leaderboard scores on"
        " (standard: written to their own section of the tables; without --tasks, the"
        " standard-track tasks only)",
    )
    p.add_argument(
        "--docs", type=path_arg, default="docs", help="the docs folder holding the plan cache (default docs)"
    )
    p.add_argument(
        "--out", type=path_arg, default=None, help="where to write the tables (default: the docs folder)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Measure, print and write the tables; exit 0."""
    from uavrl.experiments.board.certified import bounds_path, check_bounds_path, read_bounds, write_bounds
    from uavrl.experiments.board.headroom import RULE, task_headroom
    from uavrl.experiments.board.held_reference import dynamic_verdict, minimum_margins, reference_table
    from uavrl.experiments.board.references import (
        docs_cache_path,
        is_dynamic,
        read_references,
        write_references,
    )

    from uavrl.core.io import atomic_write_text, check_output_dir, check_output_file
    from uavrl.tasks.registry import get_task, tasks

    if args.tasks:  # named first: an unknown or repeated id is the error, not the folders
        from uavrl.core.errors import ConfigError

        if len(set(args.tasks)) != len(args.tasks):
            raise ConfigError(
                "--tasks", " ".join(args.tasks), "task ids, each once (a repeat is measured twice)"
            )
        for t in args.tasks:
            get_task(t)
    if args.tables_only:
        for flag in ("bounds_only", "raise_references", "all", "lookahead", "layouts", "first", "tasks"):
            if getattr(args, flag):
                from uavrl.core.errors import ConfigError

                raise ConfigError(
                    "--tables-only",
                    f"with --{flag.replace('_', '-')}",
                    "--tables-only alone (with --docs / --out): it measures nothing",
                )
        for flag, given in (("no-bounds", args.no_bounds), ("split", args.split != "eval")):
            if given:  # it would change nothing: both sections are rewritten, no bound is searched
                from uavrl.core.errors import ConfigError

                raise ConfigError(
                    "--tables-only",
                    f"with --{flag}",
                    "--tables-only alone (with --docs / --out): it rewrites both sections, searches nothing",
                )
        return _rewrite_tables(Path(args.out) if args.out else Path(args.docs))
    if args.no_bounds and args.bounds_only:
        from uavrl.core.errors import ConfigError

        raise ConfigError(
            "--no-bounds", "with --bounds-only", "one of the two (--bounds-only searches bounds)"
        )
    _check_layout_choice(args, [get_task(t) for t in args.tasks] if args.tasks else list(tasks().values()))
    docs = check_output_dir("--docs", Path(args.docs))
    out = check_output_dir("--out", Path(args.out)) if args.out else docs
    check_bounds_path(bounds_path(docs))  # before any bound is searched for
    if args.bounds_only or args.raise_references:
        from uavrl.experiments.board.incumbents import floors_path
        from uavrl.experiments.plan_cache import check_cache_path

        check_cache_path(docs_cache_path(docs))
        check_cache_path(floors_path(docs), "reference floors")
    else:
        from uavrl.experiments.board.incumbents import floors_path
        from uavrl.experiments.plan_cache import check_cache_path

        check_cache_path(docs_cache_path(docs))
        check_cache_path(floors_path(docs), "reference floors")
        for name in ("headroom.md", "headroom.json"):
            check_output_file("--out", out / name)
        _read_tables(out / "headroom.json")  # a damaged table is refused before anything is measured
    if args.bounds_only or args.raise_references:
        from uavrl.experiments.board.certified import bound_table, raise_references

        chosen_tasks = [get_task(t) for t in args.tasks] if args.tasks else list(tasks().values())
        if args.bounds_only:
            # --split standard: the standard split's held-out layouts (the standard page's column)
            layouts_of = (lambda t: split_layouts(t, "standard")) if args.split == "standard" else None
            if args.layouts:  # only the named ones, in the split's order
                layouts_of = lambda t: [L for L in split_layouts(t, args.split) if L in args.layouts]  # noqa: E731
            bound_table(chosen_tasks, docs, report=lambda row: print(json.dumps(row)), layouts_of=layouts_of)
        # a placement the search found above a cached plan raises that layout's reference
        raised = raise_references(chosen_tasks, docs, report=lambda row: print(json.dumps({"raised": row})))
        if args.raise_references:
            print(json.dumps({"references_raised": len(raised)}))
            _record_held_floors(docs, chosen_tasks, read_references(docs_cache_path(docs)))
        return 0
    cache = read_references(docs_cache_path(docs))
    if not cache and not args.all and not args.first:  # else a table of tasks "not measured"
        from uavrl.core.errors import ConfigError

        raise ConfigError(
            "--docs",
            str(docs),
            f"a docs folder holding a plan cache ({docs_cache_path(docs)} is missing or empty; "
            "without one, give --first K or --all to plan the layouts)",
        )
    bounds = read_bounds(bounds_path(docs))
    chosen = [get_task(t) for t in args.tasks] if args.tasks else list(tasks().values())
    if args.split == "standard" and not args.tasks:
        # every task: the standard track's; a paper-track task is measured there only when named
        # (the measurement that decides whether it moves to the standard track)
        off = [t.id for t in chosen if t.track != "standard"]
        if off:
            print(
                "headroom: --split standard without --tasks measures standard-track tasks only; "
                f"left out: {', '.join(off)}"
            )
        chosen = [t for t in chosen if t.track == "standard"]
    results, held = [], {}
    for task in chosen:

        def save(layout: int | None = None, task: Any = task) -> None:
            # after every layout, not once at the end: a run stopped part-way (a look-ahead takes
            # minutes a layout) keeps every plan, rollout and bound it finished (merged under the
            # caches' locks, so another writer's entries are kept)
            write_references(docs_cache_path(docs), cache)
            if is_dynamic(task):  # its floors after the entries they are floors of
                _record_held_floors(docs, [task], cache)
            write_bounds(bounds_path(docs), bounds)

        if is_dynamic(task):
            layouts = [
                L for i, L in enumerate(split_layouts(task, args.split)) if _chosen(args, task, cache, i, L)
            ]
            rows = reference_table(task, cache, layouts, with_lookahead=args.lookahead, after_layout=save)
            held[task.id] = {"rows": rows, "min": minimum_margins(rows) if rows else {}}
            if rows:
                held[task.id]["verdict"] = dynamic_verdict(rows, RULE)
            print(task.id, json.dumps(held[task.id]["min"]))
        else:
            layouts = [
                L for i, L in enumerate(split_layouts(task, args.split)) if _chosen(args, task, cache, i, L)
            ]
            # the standard split's layouts beyond a task's own have no certified bound yet: read
            # where cached, never searched for here (60-200 s a layout)
            r = task_headroom(
                task,
                cache,
                layouts,
                bounds=bounds,
                compute_bounds=args.split == "eval" and not args.no_bounds,
                after_layout=save,
            )
            results.append(r)
            print(task.id, json.dumps({k: v for k, v in r["verdict"].items()}))
        save()  # and after the task (what it computed outside a layout's row, if anything)
    command = COMMAND + (" --split standard" if args.split == "standard" else "")
    command += f" --tasks {' '.join(args.tasks)}" if args.tasks else ""
    command += (" --all" if args.all else "") + (f" --first {args.first}" if args.first else "")
    command += f" --layouts {' '.join(map(str, args.layouts))}" if args.layouts else ""
    command += " --lookahead" if args.lookahead else ""
    command += " --no-bounds" if args.no_bounds else ""
    merged = _merge(out / "headroom.json", results, held, args.split, command)
    page = render(merged)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "headroom.md", page)
    atomic_write_text(out / "headroom.json", json.dumps(merged, indent=1))
    print(f"wrote {out / 'headroom.md'} and {out / 'headroom.json'}")
    return 0


def _rewrite_tables(out: Path) -> int:
    """``--tables-only``: every verdict of ``out/headroom.json`` recomputed from its rows (the
    rule's means and the margins' CIs), and both files written again; nothing is measured. A table
    of a task no longer registered keeps the verdict it has; a table that does not render, or whose
    rows give no verdict, is refused in one line and nothing is written (a rewrite that dropped it
    would lose it: only a measuring run replaces a table)."""
    from uavrl.experiments.board.headroom import RULE, verdict
    from uavrl.experiments.board.held_reference import dynamic_verdict

    from uavrl.core.errors import ConfigError
    from uavrl.core.io import atomic_write_text, check_output_dir, check_output_file
    from uavrl.tasks.registry import get_task

    check_output_dir("--out", out)
    for name in ("headroom.md", "headroom.json"):
        check_output_file("--out", out / name)
    path = out / "headroom.json"
    if not path.exists():
        raise ConfigError("--out", str(out), "a folder holding a headroom.json to rewrite (none there)")
    old = _read_tables(path)
    std = old.get(STANDARD_SECTION)
    for where, sec in (("", old), (f"{STANDARD_SECTION}.", std if isinstance(std, dict) else {})):
        bad = _damaged(_section(sec))
        if bad:  # a measuring run drops them for its new rows; a rewrite would only lose them
            raise _unreadable_rows(path, f"{where}{', '.join(sorted(bad))}", "it does not render")
    merged = _merge(path, [], {})
    for where, sec in (("", merged), (f"{STANDARD_SECTION}.", merged.get(STANDARD_SECTION) or {})):
        for r in sec.get("static", []):
            try:
                task = get_task(r["task"])
            except ConfigError:
                continue
            try:
                r["verdict"] = verdict(task, r["rows"]) if r["rows"] else r["verdict"]
            except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                raise _unreadable_rows(path, f"{where}{r['task']}", f"{type(exc).__name__} {exc}") from None
        for t, h in (sec.get("dynamic") or {}).items():
            if h.get("rows"):
                try:
                    h["verdict"] = dynamic_verdict(h["rows"], RULE)
                except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                    raise _unreadable_rows(path, f"{where}{t}", f"{type(exc).__name__} {exc}") from None
    atomic_write_text(out / "headroom.md", render(merged))
    atomic_write_text(path, json.dumps(merged, indent=1))
    print(f"wrote {out / 'headroom.md'} and {path} (from their stored rows)")
    return 0


def _unreadable_rows(path: Path, table: str, why: str) -> Exception:
    """The one-line refusal of ``--tables-only`` when a stored table's rows give no verdict (a row
    without a score the rule reads): nothing is written, so no table is lost."""
    from uavrl.core.errors import ConfigError

    return ConfigError(
        "--out",
        str(path),
        f"a headroom.json whose tables render and give a verdict ({table}: {why}; nothing"
        " written: repair or re-measure that table)",
    )


def _record_held_floors(docs: Path, chosen: list[Any], cache: dict[str, Any]) -> None:
    """Raise the floors of the dynamic tasks' held references to what ``cache`` holds now
    (:func:`uavrl.experiments.board.held_reference.held_floors`; a floor is never lowered)."""
    from uavrl.experiments.board.held_reference import held_floors
    from uavrl.experiments.board.incumbents import update_floors

    floors = held_floors(chosen, cache)
    if floors:
        update_floors(docs, floors)


def split_layouts(task: Any, split: str) -> list[int]:
    """The layouts ``split`` measures on ``task``: its own evaluation layouts (``eval``) or the
    held-out evaluation layouts of its standard split (``standard``, the standard leaderboard's;
    for a paper-track task the same protocol's, :func:`uavrl.tasks.registry.held_out_split`, so
    that a move between the tracks rests on the layouts the standard track would score)."""
    from uavrl.tasks.registry import held_out_split

    return list(task.eval_layouts if split == "eval" else held_out_split(task).eval_layouts)


STANDARD_SECTION = "standard"
"""The key of ``headroom.json`` holding the tables measured on the standard split."""
STANDARD_TITLE = "## On the standard split's held-out evaluation layouts"


def render(merged: dict[str, Any]) -> str:
    """``headroom.md`` from the merged tables: each task's own evaluation layouts, then (where
    measured) the standard split's held-out layouts, each section with the commands behind it."""
    from uavrl.experiments.board.headroom import markdown

    page = markdown(merged["static"], COMMAND, measured_by=_said(merged.get("commands"))) + held_markdown(
        merged["dynamic"]
    )
    std = merged.get(STANDARD_SECTION)
    if std and (std.get("static") or std.get("dynamic")):
        page += "\n" + markdown(
            std.get("static", []),
            COMMAND,
            measured_by=_said(std.get("commands")),
            title=STANDARD_TITLE,
            layouts="standard split's held-out evaluation layouts (the layouts the standard leaderboard"
            " scores on, `uavrl.tasks.registry.standard_split`)",
        )
        page += held_markdown(std.get("dynamic", {}), title="### Dynamic tasks on the standard split")
    return page + ci_summary(merged)


def ci_summary(merged: dict[str, Any]) -> str:
    """The page's closing section: per section, the standard-track tasks whose verdict by the means
    is not firm at the 95% CI (``meets (mean), within CI``) and the paper-track tasks that fall short
    by the means but whose CI reaches the thresholds; each track as registered, unchanged."""
    from uavrl.experiments.board.headroom import at_ci
    from uavrl.experiments.board.rule_ci import FAILS_FEW, FAILS_WITHIN, MEETS_FEW, MEETS_WITHIN

    from uavrl.core.errors import ConfigError
    from uavrl.tasks.registry import get_task

    def track(tid: str) -> str | None:
        try:
            return get_task(tid).track
        except ConfigError:
            return None

    lines = ["", "## The rule at the 95% CI", ""]
    lines.append(
        "The track is decided by the means (`meets the rule`); no task was moved by its CI. Where the"
        " two forms disagree:"
    )
    lines.append("")
    std = merged.get(STANDARD_SECTION) or {}
    for name, sec in (("own evaluation layouts", merged), ("standard split", std)):
        verdicts = [
            (r["task"], r.get("verdict") or {}, len(r.get("rows") or [])) for r in sec.get("static", [])
        ]
        verdicts += [
            (t, h.get("verdict") or {}, len(h.get("rows") or []))
            for t, h in (sec.get("dynamic") or {}).items()
        ]
        soft = [
            f"`{t}` ({n} layout{'s' if n != 1 else ''}: {at_ci(v)})"
            for t, v, n in verdicts
            if v.get("at_ci") in (MEETS_WITHIN, MEETS_FEW) and track(t) == "standard"
        ]
        near = [
            f"`{t}` ({n} layout{'s' if n != 1 else ''}: {at_ci(v)})"
            for t, v, n in verdicts
            if v.get("at_ci") in (FAILS_WITHIN, FAILS_FEW) and track(t) == "paper"
        ]
        lines.append(
            f"- {name}: standard-track tasks that meet the rule by the means but not at every lower"
            f" 95% bound, or on too few layouts to tell: {', '.join(soft) or 'none'}; paper-track tasks"
            f" short of it by the means whose CI reaches the thresholds (or too few layouts to tell):"
            f" {', '.join(near) or 'none'}."
        )
    return "\n".join(lines) + "\n"


def _said(commands: Any) -> str | None:
    if isinstance(commands, str):
        return commands  # a description written by hand
    if isinstance(commands, list) and commands and all(isinstance(c, str) for c in commands):
        return ", ".join(f"`{c}`" for c in commands) + " (seed 0)"
    return None


def _chosen(args: argparse.Namespace, task: Any, cache: dict[str, Any], index: int, layout: int) -> bool:
    from uavrl.experiments.board.references import reference_key

    named = layout in (getattr(args, "layouts", None) or ())
    return bool(args.all or index < args.first or named or reference_key(task, layout) in cache)


def _check_layout_choice(args: argparse.Namespace, chosen: list[Any]) -> None:
    """Refuse, in one line and before anything is measured, a ``--first`` past the most layouts a
    chosen task has on the split measured, and a ``--layouts`` entry that is a layout of none of
    them (either would silently measure less than asked)."""
    from uavrl.core.errors import ConfigError

    if args.split == "standard" and not args.tasks:
        chosen = [t for t in chosen if t.track == "standard"]
    if not chosen:
        return
    counts = {t.id: len(split_layouts(t, args.split)) for t in chosen}
    most = max(counts.values())
    if args.first > most:
        top = max(counts, key=lambda t: counts[t])
        raise ConfigError(
            "--first",
            args.first,
            f"0 to {most} (the evaluation layouts {top} has on the {args.split} split, the most of"
            " the chosen tasks)",
        )
    if args.layouts:
        known = sorted({L for t in chosen for L in split_layouts(t, args.split)})
        for L in args.layouts:
            if L not in known:
                shown = ", ".join(map(str, known[:40])) + (" ..." if len(known) > 40 else "")
                raise ConfigError(
                    "--layouts",
                    L,
                    f"an evaluation layout of the {args.split} split of a chosen task: {shown}",
                )
        if len(set(args.layouts)) != len(args.layouts):
            raise ConfigError("--layouts", " ".join(map(str, args.layouts)), "layout ids, each once")


def _merge(
    path: Path,
    results: list[dict[str, Any]],
    held: dict[str, Any],
    split: str = "eval",
    command: str | None = None,
) -> dict[str, Any]:
    """The tables already in ``path`` with this run's tasks replaced in the section of ``split``
    (a run of some tasks keeps the others' rows, and the other section whole), ``command`` added to
    the section's commands; a missing file starts empty, an unreadable one is refused
    (:func:`_read_tables`: replacing it would drop every other task's rows)."""
    old = _read_tables(path)
    top = _section(old)
    std = _section(old.get(STANDARD_SECTION) if isinstance(old.get(STANDARD_SECTION), dict) else {})
    _update(std if split == "standard" else top, results, held, path, command)
    for sec in (top, std):
        sec["static"] = list(sec["static"].values()) if isinstance(sec["static"], dict) else sec["static"]
    merged = {"static": top["static"], "dynamic": top["dynamic"]}
    if top["commands"] is not None:
        merged["commands"] = top["commands"]
    if std["static"] or std["dynamic"]:
        merged[STANDARD_SECTION] = {
            "static": std["static"],
            "dynamic": std["dynamic"],
            "commands": std["commands"],
        }
    return merged


def _read_tables(path: Path) -> dict[str, Any]:
    """The tables a ``headroom.json`` holds ({} when there is none, or when it is JSON but not an
    object: no rows to keep); a file that is not JSON (torn, a merge conflict's markers, not UTF-8)
    is refused in one line naming it, so the run does not replace the rows it may still hold (every
    other task's) with its own alone."""
    from uavrl.core.errors import ConfigError

    if not path.exists():
        return {}
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        why = type(exc).__name__
    else:
        return old if isinstance(old, dict) else {}
    raise ConfigError(
        "--out",
        str(path),
        f"a headroom.json written by {COMMAND} (this one is not readable: {why}; the run would drop"
        " every other task's rows: repair it, or move it aside to start the tables afresh)",
    )


def _section(old: dict[str, Any]) -> dict[str, Any]:
    """One section of a ``headroom.json`` read back: its static rows, dynamic tables and commands."""
    try:
        static = {
            r["task"]: r for r in old["static"] if isinstance(r, dict) and isinstance(r.get("task"), str)
        }
        dynamic = {
            k: v for k, v in dict(old["dynamic"]).items() if isinstance(k, str) and isinstance(v, dict)
        }
    except (KeyError, TypeError, ValueError):
        static, dynamic = {}, {}
    commands = old.get("commands")
    if not (
        isinstance(commands, str)
        or (isinstance(commands, list) and all(isinstance(c, str) for c in commands))
    ):
        commands = None
    return {"static": static, "dynamic": dynamic, "commands": commands}


def _update(
    section: dict[str, Any],
    results: list[dict[str, Any]],
    held: dict[str, Any],
    path: Path,
    command: str | None,
) -> None:
    """Replace the section's rows of this run's tasks, drop the damaged ones, add ``command``."""
    static, dynamic = section["static"], section["dynamic"]
    # a row of the old file is kept only where it renders (a damaged one is dropped, not a traceback)
    bad = _damaged(section)
    for t in bad:
        static.pop(t, None)
        dynamic.pop(t, None)
    if bad:
        print(f"headroom: {path}: damaged rows dropped: {', '.join(sorted(bad))}", file=sys.stderr)
    static.update({r["task"]: r for r in results})
    dynamic.update(held)
    from uavrl.experiments.board.headroom import RULE
    from uavrl.experiments.board.held_reference import dynamic_verdict

    for h in dynamic.values():  # tables written before the verdict was kept
        if h.get("rows") and "verdict" not in h:
            h["verdict"] = dynamic_verdict(h["rows"], RULE)
    section["static"] = list(static.values())
    if command is not None and (results or held):
        if isinstance(section["commands"], str):  # a hand-written description: the new command after it
            if f"`{command}`" not in section["commands"]:
                section["commands"] += f"; `{command}` (seed 0)"
        else:
            section["commands"] = list(dict.fromkeys([*(section["commands"] or []), command]))


def _damaged(section: dict[str, Any]) -> list[str]:
    """The tasks of a section read back (:func:`_section`) whose stored table does not render."""
    from uavrl.experiments.board.headroom import markdown

    bad = [t for t, r in section["static"].items() if not _renders(markdown, [r], COMMAND)]
    return bad + [t for t, h in section["dynamic"].items() if not _renders(held_markdown, {t: h})]


def _renders(render: Any, *args: Any) -> bool:
    try:
        render(*args)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError):
        return False
    return True


def held_markdown(held: dict[str, Any], title: str = "## Dynamic tasks: the held reference") -> str:
    """The dynamic tasks' table: the smallest margins of the re-planner and of the held reference."""
    from uavrl.experiments.board.headroom import CI_TEXT, RULE, at_ci
    from uavrl.experiments.board.held_reference import dynamic_verdict
    from uavrl.experiments.board.rule_ci import fmt_ci

    if not held:
        return ""
    lines = [
        "",
        title,
        "",
        "Per evaluation layout (seed 0), every shipped non-learning policy played in the task's world"
        " (`planner`: the re-planning reference, `planner_static`, `circle` = mec_hover, `greedy`,"
        " `hindsight`,"
        " `random_walk`, `hover`, and `lookahead` where `--lookahead` played it: the static plan kept"
        " unless a rollout in a copy of the world finds a placement for the world to come, or a"
        " hold of the battery, that scores more, so never below `planner_static` or `circle` by"
        " construction); the held reference is the best of them. Smallest margins over the"
        " measured layouts, in the task's metric. " + CI_TEXT,
        "",
        "| task | layouts | re-planner - planner_static | re-planner - circle | look-ahead layouts |"
        " look-ahead - planner_static | look-ahead - circle | held - planner_static |"
        " held - circle | layouts where the re-planner is not the best | held - hover (mean) | [95% CI] |"
        " held - best baseline (mean) | [95% CI] | meets the rule | fails | at the 95% CI |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for tid, h in held.items():
        m = h["min"]
        if not m:
            lines.append(f"| {tid} | 0 | | | | | not measured |")
            continue
        cells = [tid, str(len(h["rows"]))] + [
            f"{m[k]:.3f}" for k in ("replan_over_static", "replan_over_circle")
        ]
        cells.append(str(m.get("lookahead_layouts", 0)))
        cells += [f"{m[k]:.3f}" if k in m else "" for k in ("lookahead_over_static", "lookahead_over_circle")]
        cells += [f"{m[k]:.3f}" for k in ("held_over_static", "held_over_circle")]
        cells.append(str(m["replanner_beaten_on"] or "none"))
        v = h.get("verdict") or dynamic_verdict(h["rows"], RULE)
        ci = v.get("ci") or {}
        cells += [f"{v['held_minus_hover']:.3f}", fmt_ci(ci.get("held_minus_hover"))]
        cells += [f"{v['held_minus_best_baseline']:.3f}", fmt_ci(ci.get("held_minus_best_baseline"))]
        cells += ["yes" if v["ranked"] else "no", ", ".join(v["fails"]), at_ci(v)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
