"""Do stored leaderboard runs still reproduce on the current code? Re-run their first budget points.

A run is a pure function of its spec (:mod:`.runs`), so the current code, given a stored run's spec,
should write the same result rows, unless the code that trains or evaluates changed. This module
re-runs a stored run to its first ``points`` budget points (every step up to there is the full
run's: the agent plans for the run's whole budget, trains and is evaluated at each point in turn,
the best point so far evaluated again; only the fresh split, after the last point, is skipped) and
compares each point's counts (episodes, joint steps, UAV transitions) and per-layout metrics with
the stored ones. ``--record`` keeps each run's outcome in ``<out>/reproduced.json`` as soon as that
run ends (rewritten atomically), so a check stopped part-way keeps the runs it finished; the page
cites the file.

    python -m uavrl.experiments.board.reproduce --out docs/leaderboard/runs/standard \\
        --runs paper-voice-v1/ppo_batch/seed0,paper-voice-v1/dqn_batch/seed0 --points 1 --record
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavrl.experiments.board import manifest as mf
from uavrl.experiments.board.runs import (
    MANIFEST_FILE,
    RESULT_FILE,
    BoardRun,
    _one_torch_thread,
    _train_and_evaluate,
)
from uavrl.experiments.board.sweep import RUNS_DIR

from uavrl.core.errors import ConfigError, run_module
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.core.loaders import read_json
from uavrl.tasks.registry import get_task

RECORD_FILE = "reproduced.json"
"""The record, in the run directory, of the stored runs re-run on later code (see :func:`record`)."""
COMPARED = ("budget", "episodes", "joint_steps", "uav_steps", "layouts")
"""The fields of a budget point that must be equal for a run to reproduce."""


def point_differences(stored: Sequence[dict[str, Any]], now: Sequence[dict[str, Any]]) -> list[str]:
    """Every field of :data:`COMPARED` in which the points ``now`` differ from ``stored`` (one
    line each, naming the point, the field or layout, and both values); [] when identical."""
    out = []
    if len(stored) != len(now):
        out.append(f"points: {len(stored)} stored, {len(now)} now")
    for k, (a, b) in enumerate(zip(stored, now)):
        for name in COMPARED[:-1]:
            if a.get(name) != b.get(name):
                out.append(f"point {k} {name}: stored {a.get(name)}, now {b.get(name)}")
        la, lb = a.get("layouts") or {}, b.get("layouts") or {}
        for layout in sorted(set(la) | set(lb), key=str):
            if la.get(layout) != lb.get(layout):
                out.append(f"point {k} layout {layout}: stored {la.get(layout)}, now {lb.get(layout)}")
    return out


def load_run(run_dir: Path, points: int = 1) -> tuple[dict[str, Any], dict[str, Any], BoardRun, Any]:
    """The stored run in ``run_dir`` (its manifest, result, spec and task), refused in one line
    when it cannot be re-run to ``points`` budget points: unreadable or foreign files, too few
    points, a task changed since (checked for every run before the first is re-run)."""
    run_dir = Path(run_dir)
    meta = read_json(run_dir / MANIFEST_FILE, "run manifest", dict)
    stored = read_json(run_dir / RESULT_FILE, "run result", dict)
    try:
        spec = BoardRun.from_dict(meta["spec"])
        spec.key()
    except (KeyError, TypeError, ValueError, AttributeError):
        raise ConfigError(
            "--runs", str(run_dir), "a finished run (its manifest.json holds no run spec)"
        ) from None
    if not isinstance(stored.get("points"), list) or not all(isinstance(x, dict) for x in stored["points"]):
        raise ConfigError("--runs", str(run_dir), "a finished run (its result.json holds no points)")
    if not 1 <= int(points) <= len(spec.budget):
        raise ConfigError("--points", points, f"1 to {len(spec.budget)} (the run's budget points)")
    task = get_task(spec.task)
    if task.spec_hash() != spec.task_hash:
        raise ConfigError(f"task {spec.task} hash", spec.task_hash, f"{task.spec_hash()} (this code's)")
    return meta, stored, spec, task


def reproduce(run_dir: Path, points: int = 1) -> dict[str, Any]:
    """Re-run the stored run in ``run_dir`` to its first ``points`` budget points with the current
    code; returns the outcome (the run, the commits that wrote and re-ran it, ``identical`` and
    the differences, wall-clock in s and load)."""
    meta, stored, spec, task = load_run(run_dir, points)
    _one_torch_thread()
    load_start = mf.load_average()
    t0 = time.perf_counter()
    result, _ = _train_and_evaluate(spec, task, stop_after=int(points))
    wall = time.perf_counter() - t0
    diffs = point_differences(stored["points"][: int(points)], result["points"])
    return {
        "spec_key": spec.key(),
        "task": spec.task,
        "agent": spec.label,
        "seed": spec.seed,
        "points": int(points),
        "budget": list(spec.budget[: int(points)]),
        "unit": "UAV transitions" if spec.unit == "uav_steps" else "episodes",
        "stored_commit": (meta.get("code") or {}).get("commit", "unknown"),
        "checked_commit": mf.code_version().get("commit", "unknown"),
        "identical": not diffs,
        "differences": diffs,
        "wall_time_s": round(wall, 1),
        "load_start": load_start,
        "load_end": mf.load_average(),
    }


def record(out: Path, entries: Sequence[dict[str, Any]]) -> Path:
    """Add ``entries`` to ``<out>/reproduced.json`` (one per run and checked commit: a re-check on
    the same commit replaces the older entry)."""
    path = Path(out) / RECORD_FILE
    kept = read_record(out)
    new = {(e["spec_key"], e["checked_commit"]) for e in entries}
    kept = [e for e in kept if (e.get("spec_key"), e.get("checked_commit")) not in new]
    atomic_write_text(path, strict_json({"checks": [*kept, *entries]}, indent=1) + "\n")
    return path


def read_record(out: Path) -> list[dict[str, Any]]:
    """The checks :func:`record` kept under ``out`` ([] when none)."""
    path = Path(out) / RECORD_FILE
    if not path.exists():
        return []
    data = read_json(path, "reproduction record", dict)
    checks = data.get("checks", [])
    if not isinstance(checks, list):
        raise ConfigError("--record", str(path), "a reproduction record (its checks a list)")
    return [e for e in checks if isinstance(e, dict)]


def record_sentence(entries: Sequence[dict[str, Any]]) -> str:
    """What the page says about the reproduction checks (empty when there are none)."""
    if not entries:
        return ""
    parts = []
    for e in entries:
        budget = ", ".join(f"{b:g}" for b in e.get("budget", []))
        what = "identical" if e.get("identical") else f"{len(e.get('differences', []))} differences"
        parts.append(
            f"`{e.get('task')}` {e.get('agent')} seed {e.get('seed')} to {budget} "
            f"({e.get('unit', 'UAV transitions')}), stored on `{str(e.get('stored_commit'))[:12]}`, "
            f"re-run on `{str(e.get('checked_commit'))[:12]}`: {what}"
        )
    same = all(e.get("identical") for e in entries)
    verdict = (
        "every re-run wrote the stored result rows again (counts and per-layout metrics)"
        if same
        else "the runs with differences do not reproduce on that code (see `reproduced.json` for each)"
    )
    return (
        f"Reproduction ({RECORD_FILE} in the run directory, `python -m "
        "uavrl.experiments.board.reproduce`): stored runs re-run on later code to their first "
        "budget points: " + "; ".join(parts) + f". {verdict[0].upper()}{verdict[1:]}."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    from uavrl.experiments.commands.common import Parser, int_at_least, path_arg

    p = Parser(prog="python -m uavrl.experiments.board.reproduce", description=__doc__)
    p.add_argument("--out", type=path_arg, required=True, help="the leaderboard's run directory")
    p.add_argument("--runs", required=True, help="comma-separated run paths under OUT/runs/")
    p.add_argument(
        "--points", type=int_at_least(1, "--points"), default=1, help="budget points to re-run (default 1)"
    )
    p.add_argument("--record", action="store_true", help=f"keep the outcome in OUT/{RECORD_FILE}")
    args = p.parse_args(argv)
    names = [r for r in args.runs.split(",") if r]
    if not names or len(set(names)) != len(names):  # a repeat would re-run the same run twice
        raise ConfigError("--runs", args.runs, "comma-separated run paths under OUT/runs/, each once")
    dirs = [args.out / RUNS_DIR / r for r in names]
    for d in dirs:  # refused before anything runs
        if not (d / MANIFEST_FILE).is_file():
            raise ConfigError("--runs", str(d), "a finished run directory (with its manifest.json)")
        load_run(d, args.points)
    if args.record:
        read_record(args.out)  # a damaged record fails now, not after the first run
    entries = []
    for d in dirs:
        e = reproduce(d, args.points)
        entries.append(e)
        print(
            f"{d}: {'identical' if e['identical'] else 'DIFFERS'} ({e['wall_time_s']:.0f} s)"
            + "".join(f"\n  {x}" for x in e["differences"]),
            flush=True,
        )
        if args.record:  # each run's outcome kept as it ends (atomically): a stopped check keeps it
            print(f"recorded in {record(args.out, [e])}", flush=True)
    return 0 if all(e["identical"] for e in entries) else 1


if __name__ == "__main__":
    run_module(main)
