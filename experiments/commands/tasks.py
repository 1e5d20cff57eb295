"""``uavrl tasks``: the benchmark tasks, one line each, or one task's frozen spec."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import path_arg

NAME = "tasks"
HELP = "list the benchmark tasks (one line each), or print one task's frozen spec"


def add_parser(sub: Any) -> None:
    """Add ``tasks`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Named, versioned tasks: config, training and held-out evaluation layouts, "
        "start mode, budget, evaluation protocol, and the spec hash every run records.",
    )
    p.add_argument("name", nargs="?", help="a task id or name: print its whole spec as JSON")
    p.add_argument(
        "--docs",
        type=path_arg,
        default="docs",
        help="the docs folder whose headroom.json (written by `uavrl headroom`) says which tasks meet "
        "the headroom rule (default docs)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the list (with each task's track and whether it meets the headroom rule), or the
    task's spec as JSON."""
    from uavrl.experiments.board.headroom import measured_verdicts

    from uavrl.tasks.registry import SUPERSEDED, get_task, tasks

    if args.name is not None:
        import json

        task = get_task(args.name)  # "" (or any unknown name) is refused with the task names
        print(json.dumps({**task.to_dict(), "id": task.id, "spec_hash": task.spec_hash()}, indent=2))
        return 0
    verdicts = measured_verdicts(Path(args.docs) / "headroom.json")
    # a standard-track task is ranked on its standard split's held-out layouts: its rule is read there
    on_standard = measured_verdicts(Path(args.docs) / "headroom.json", split="standard")
    print(
        f"{'task':24s} {'hash':16s}  {'track':8s} {'rule':10s} {'protocol':11s} {'start':6s} "
        "layouts, budget  description"
    )
    for task in tasks().values():
        measured = on_standard if task.track == "standard" else verdicts
        ranked, fails = measured.get(task.id, (None, []))
        rule = "unmeasured" if ranked is None else "meets" if ranked else "below"
        marks = f"  [below the rule: {', '.join(fails)}]" if fails else ""
        if task.id in SUPERSEDED:
            marks += f"  [superseded by {SUPERSEDED[task.id]}]"
        print(task.summary_line(rule) + marks)
    print(
        "track: where the task is ranked (standard: held-out layouts; paper: the per-layout protocol "
        f"only); rule: whether it meets the headroom rule as measured in {args.docs}/headroom.json (a "
        "standard-track task on its standard split's held-out layouts, `uavrl headroom --split standard`; "
        "a paper-track task on its own evaluation layouts); "
        "a superseded task (paper track only) stays loadable by id and hash"
    )
    return 0
