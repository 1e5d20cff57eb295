"""A leaderboard sweep: every cell's run specs, on disk before anything runs, through any launcher.

:func:`plan` writes ``<out>/sweep.json`` (every spec and its key) before a run starts, so what a
sweep is made of never depends on which runs finished. :func:`run` launches the specs not yet
finished through :func:`uavrl.experiments.launch.map_runs` (the process pool, Ray or submitit:
the same path as ``uavrl run``) and then reads every result back from disk, so the results are the
same whichever launcher ran them, and a sweep killed at any point resumes with ``--resume``: a
run whose manifest matches its spec is read back, any other is run again (a killed run leaves no
directory, only a staging folder that is removed).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavrl.experiments.board.runs import BoardRun, clear_partial, execute, finished, read_manifest
from uavrl.experiments.launch import map_runs
from uavrl.experiments.plan_cache import set_aside_unreadable

from uavrl.core.errors import ConfigError, RunError, UavrlError
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.core.loaders import read_json

PLAN_FILE = "sweep.json"
INVOCATIONS_FILE = "invocations.json"
"""The record, in ``<out>``, of every finished invocation that ran runs there (its wall-clock and load)."""
RUNS_DIR = "runs"
"""The folder of ``<out>`` that holds the run directories."""


def plan(specs: Sequence[BoardRun], out: Path) -> Path:
    """Write the sweep's specs to ``<out>/sweep.json`` (refusing two specs of one directory)."""
    where: dict[Path, BoardRun] = {}
    for s in specs:
        d = s.directory(Path(out) / RUNS_DIR)
        if d in where and where[d] != s:
            raise ConfigError("sweep", str(d), "one spec per run directory (two differ there)")
        where[d] = s
    path = Path(out) / PLAN_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [strict_json({"key": s.key(), **s.to_dict()}, separators=(",", ":")) for s in dict.fromkeys(specs)]
    atomic_write_text(path, '{"runs": [\n' + ",\n".join(rows) + "\n]}\n")  # one run a line
    return path


def refuse_unfinished(specs: Sequence[BoardRun], out: Path) -> None:
    """A ConfigError naming ``--read-only`` when a run of ``specs`` is not finished under ``out``."""
    specs = list(dict.fromkeys(specs))
    root = Path(out) / RUNS_DIR
    missing = [s for s in specs if finished(s, root) is None]
    if missing:
        raise ConfigError(
            "--read-only",
            f"{len(missing)} of {len(specs)} runs not finished (the first: {missing[0].directory(root)})",
            "a run directory whose every run of this sweep is finished (run it without --read-only)",
        )


def run(
    specs: Sequence[BoardRun],
    out: Path,
    jobs: int = 1,
    launcher: str = "local",
    address: str | None = None,
    cluster: str = "auto",
    resume: bool = False,
    show_progress: bool = True,
    read_only: bool = False,
) -> list[dict[str, Any]]:
    """Run every spec (with ``resume``, only those not finished) and return each one's result
    and manifest, read back from disk, in the order of ``specs``. ``read_only``: run nothing,
    refuse (before writing anything) a sweep with a run not finished, and leave the staging
    folders of runs under way alone (another sweep may be running in ``out``)."""
    specs = list(dict.fromkeys(specs))
    root = Path(out) / RUNS_DIR
    if read_only:
        refuse_unfinished(specs, out)
    plan(specs, out)
    if not read_only:  # a read-only re-render runs nothing, so it cannot tell a killed run from a live one
        clear_partial(root)
    todo = [s for s in specs if not ((resume or read_only) and finished(s, root) is not None)]
    if todo:
        fn = functools.partial(execute, root=root, resume=resume)
        map_runs(
            fn,
            todo,
            jobs=jobs,
            launcher=launcher,
            address=address,
            folder=Path(out) / "submitit",
            cluster=cluster,
            show_progress=show_progress,
        )
    out_rows = []
    for s in specs:
        result = finished(s, root)
        if result is None:
            raise RunError(s.directory(root), "the run ended without its manifest")
        out_rows.append({"spec": s, "result": result, "manifest": read_manifest(s, root)})
    return out_rows


def unfinished(specs: Sequence[BoardRun], out: Path) -> int:
    """How many of ``specs`` have no finished run under ``out``."""
    return sum(unfinished_by_task(specs, out).values())


def unfinished_by_task(specs: Sequence[BoardRun], out: Path) -> dict[str, int]:
    """Per task, how many of its ``specs`` have no finished run under ``out`` (tasks with none left)."""
    root = Path(out) / RUNS_DIR
    counts: dict[str, int] = {}
    for s in dict.fromkeys(specs):
        if finished(s, root) is None:
            counts[s.task] = counts.get(s.task, 0) + 1
    return counts


def record_invocation(out: Path, entry: dict[str, Any]) -> None:
    """Append ``entry`` (an invocation that ran runs: its tasks, runs run in all and per task
    (``runs_by_task``), wall-clock in s, load averages at its start and end) to
    ``<out>/invocations.json``. A file there that does not read is kept beside it
    (``invocations.json.damaged``, said on stderr), not replaced by this entry alone."""
    set_aside_unreadable(Path(out) / INVOCATIONS_FILE, "leaderboard invocations")
    entries = read_invocations(out)
    entries.append(entry)
    atomic_write_text(Path(out) / INVOCATIONS_FILE, strict_json({"invocations": entries}, indent=1) + "\n")


def read_invocations(out: Path) -> list[dict[str, Any]]:
    """The invocations :func:`record_invocation` recorded under ``out`` ([] when none or unreadable)."""
    path = Path(out) / INVOCATIONS_FILE
    if not path.exists():
        return []
    try:
        data = read_json(path, "leaderboard invocations", dict)
    except (OSError, ValueError, UavrlError):
        return []
    return [e for e in data.get("invocations", []) if isinstance(e, dict)]


def runs_by_task(entries: Sequence[dict[str, Any]]) -> list[tuple[dict[str, int], bool]]:
    """Per recorded invocation, the runs it ran per task and whether that is inferred.

    An entry with ``runs_by_task`` says so itself. An older entry records only its task list and
    its runs in all: a ``--resume`` invocation runs only what is not finished, so its runs are
    those of the tasks it named first (no earlier entry named them), shared evenly among them;
    an older entry that named no new task is attributed to none (``{}``)."""
    seen: set[str] = set()
    out: list[tuple[dict[str, int], bool]] = []
    for e in entries:
        tasks = [str(t) for t in e.get("tasks") or [] if isinstance(t, str)]
        given = e.get("runs_by_task")
        if isinstance(given, dict):
            out.append(({str(t): int(n) for t, n in given.items() if isinstance(n, int)}, False))
        else:
            new = [t for t in dict.fromkeys(tasks) if t not in seen]
            runs = int(e.get("runs_run", 0) or 0)
            share = {t: runs // len(new) + (k < runs % len(new)) for k, t in enumerate(new)} if new else {}
            out.append((share, True))
        seen.update(tasks)
    return out


def invocations_sentence(entries: Sequence[dict[str, Any]], tasks: Sequence[str] | None = None) -> str:
    """What the recorded invocations cost end to end (their wall-clock summed, the load range).

    ``tasks``: the page's tasks; then only the invocations that ran runs of them are counted, and
    only those runs (:func:`runs_by_task`); an invocation that also ran runs of other tasks is
    counted whole in the wall-clock and said to be, and those that ran only other tasks' runs
    are named apart."""
    if not entries:
        return ""
    if tasks is None:
        kept, mixed, other = list(entries), [], []
        runs = sum(int(e.get("runs_run", 0)) for e in entries)
        inferred = False
    else:
        page = set(tasks)
        attributed = runs_by_task(entries)
        kept = [e for e, (by, _) in zip(entries, attributed) if any(t in page for t in by)]
        other = [e for e, (by, _) in zip(entries, attributed) if not any(t in page for t in by)]
        mixed = [
            e for e, (by, _) in zip(entries, attributed) if any(t in page for t in by) and set(by) - page
        ]
        runs = sum(n for by, _ in attributed for t, n in by.items() if t in page)
        inferred = any(inf for e, (by, inf) in zip(entries, attributed) if any(t in page for t in by))
    if not kept:
        return ""
    wall = sum(float(e.get("wall_time_s", 0.0)) for e in kept)
    loads = [float(e[k][0]) for e in kept for k in ("load_start", "load_end") if e.get(k)]
    text = (
        f"The {len(kept)} invocation(s) that ran these runs (`{INVOCATIONS_FILE}` in the run "
        f"directory) took {wall / 60:.1f} min end to end for {runs} runs"
        + (" of this page's tasks" if tasks is not None else "")
    )
    if loads:
        text += f", 1-minute load average {min(loads):.1f} to {max(loads):.1f} at their starts and ends"
    if mixed:
        text += f" ({len(mixed)} of them also ran runs of tasks not on this page, in that wall-clock)"
    text += "."
    if inferred:
        text += (
            " Older invocations record no runs per task; theirs are counted as the runs of the tasks "
            "each named first (a `--resume` invocation runs only what is not finished)."
        )
    if other:
        wall_other = sum(float(e.get("wall_time_s", 0.0)) for e in other)
        runs_other = sum(int(e.get("runs_run", 0)) for e in other)
        text += (
            f" {len(other)} other invocation(s) recorded there ran {runs_other} runs of tasks not on "
            f"this page ({wall_other / 60:.1f} min), not counted here."
        )
    return text
