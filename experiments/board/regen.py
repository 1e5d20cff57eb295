"""The price of a row: one task's whole row set regenerated from scratch, timed, compared with the
stored runs, and the whole page's cost extrapolated from it.

The page's runs were made by many invocations over days, at other loads and with two jobs, so their
summed wall-clock is not what regenerating the page costs. This module reads a *scratch* run
directory that the page's own command restricted to one task wrote from nothing (``uavrl
leaderboard --tasks T ... --out SCRATCH``: no ``--resume``, no ``--docs``, so every run of the
task's row set was run by that one invocation, with the committed plan cache), takes that
invocation's wall-clock and load from its ``invocations.json``, and compares every run's result
with the stored run of the same directory: field by field, naming the fields that differ (the
fresh split is drawn at run time, so its layouts differ by design; a field added to the results
since a run was stored differs too). ``--record`` keeps the outcome in ``<out>/regenerated.json``
(one entry per task, rewritten atomically) and the page's Provenance cites it: the measured
wall-clock of that task's row set, and the whole page's extrapolated from it by the ratio of that
measured wall-clock to the stored runs' own wall-clock of the task (labelled as extrapolated).

    python -m uavrl.experiments.board.regen --scratch runs/regen-paper-rate-v1 \\
        --out docs/leaderboard/runs/standard --task paper-rate-v1 --record
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavrl.experiments.board.runs import MANIFEST_FILE, RESULT_FILE
from uavrl.experiments.board.sweep import RUNS_DIR, read_invocations

from uavrl.core.errors import ConfigError, run_module
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.core.loaders import read_json
from uavrl.tasks.registry import get_task

RECORD_FILE = "regenerated.json"
"""The record, in the run directory, of the timed from-scratch regenerations (see :func:`record`)."""
WHY = {
    "fresh": "its layouts are drawn at run time",
    "train_layouts_seen": "now the batch copies' layouts",
    "train_layouts_from": "a field added since",
    "train_batches": "a field added since",
}
"""Why a result field is expected to differ from a run stored earlier (the page says so beside it)."""
SCORED = ("points", "absolute")
"""The result fields the page's scores are computed from."""


def _runs(root: Path, task: str) -> dict[str, Path]:
    """The finished runs of ``task`` under a run directory: ``label/seedN`` -> its folder."""
    base = Path(root) / RUNS_DIR / task
    return {
        p.parent.relative_to(base).as_posix(): p.parent
        for p in sorted(base.glob(f"*/*/{MANIFEST_FILE}"))
        if (p.parent / RESULT_FILE).is_file()
    }


def _read(path: Path, what: str) -> dict[str, Any]:
    return read_json(path, what, dict)


def compare(scratch: Path, out: Path, task: str) -> dict[str, Any]:
    """Every scratch run of ``task`` against the stored run of the same folder: ``runs`` compared,
    ``missing`` (stored runs the scratch directory lacks and scratch runs with no stored one),
    ``identical`` (runs whose results are equal in every field), ``differing`` (field -> how many
    runs differ there) and the runs' own wall-clock summed (s) in each."""
    new, old = _runs(scratch, task), _runs(out, task)
    differing: dict[str, int] = {}
    identical = 0
    own_new = own_old = 0.0
    for name in sorted(set(new) & set(old)):
        a = _read(new[name] / RESULT_FILE, "leaderboard run result")
        b = _read(old[name] / RESULT_FILE, "leaderboard run result")
        fields = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        for k in fields:
            differing[k] = differing.get(k, 0) + 1
        identical += not fields
        own_new += float(_read(new[name] / MANIFEST_FILE, "run manifest")["timing"]["wall_time_s"])
        own_old += float(_read(old[name] / MANIFEST_FILE, "run manifest")["timing"]["wall_time_s"])
    return {
        "runs": len(set(new) & set(old)),
        "missing": sorted(set(new) ^ set(old)),
        "identical": identical,
        "differing": differing,
        "runs_own_wall_s": round(own_new, 1),
        "stored_runs_own_wall_s": round(own_old, 1),
    }


def timed_invocation(scratch: Path, task: str, runs: int) -> dict[str, Any]:
    """The scratch directory's one invocation, which must have run all ``runs`` runs of ``task``
    and nothing else (else a ConfigError naming ``--scratch``)."""
    entries = read_invocations(scratch)
    want = {task: runs}
    if len(entries) != 1 or entries[0].get("runs_by_task") != want:
        got = [e.get("runs_by_task", e.get("runs_run")) for e in entries]
        raise ConfigError(
            "--scratch",
            f"{scratch} (invocations: {got})",
            f"a run directory that one invocation wrote from scratch: runs_by_task {want}",
        )
    return entries[0]


def timing_entry(scratch: Path, out: Path, task: str, command: str) -> dict[str, Any]:
    """The record of one timed regeneration (see the module's docstring)."""
    compared = compare(scratch, out, task)
    if not compared["runs"] or compared["missing"]:
        raise ConfigError(
            "--scratch",
            str(scratch),
            f"the whole row set of {task} as stored (differs in {compared['missing']})",
        )
    inv = timed_invocation(scratch, task, compared["runs"])
    first = sorted(_runs(scratch, task).values())[0]
    code = _read(first / MANIFEST_FILE, "run manifest").get("code", {})
    return {
        "task": task,
        "command": command,
        "wall_time_s": float(inv["wall_time_s"]),
        "load_start": inv.get("load_start"),
        "load_end": inv.get("load_end"),
        "jobs": inv.get("jobs", 1),
        "launcher": inv.get("launcher", "local"),
        "commit": str(code.get("commit", "unknown")),
        **compared,
    }


def record(out: Path, entry: dict[str, Any]) -> Path:
    """Keep ``entry`` in ``<out>/regenerated.json`` (replacing an earlier one of its task)."""
    entries = [e for e in read_record(out) if e.get("task") != entry["task"]] + [entry]
    path = Path(out) / RECORD_FILE
    atomic_write_text(path, strict_json({"timings": entries}, indent=1) + "\n")
    return path


def read_record(out: Path) -> list[dict[str, Any]]:
    """The timings :func:`record` kept under ``out`` ([] when none)."""
    path = Path(out) / RECORD_FILE
    if not path.exists():
        return []
    timings = read_json(path, "regeneration record", dict).get("timings", [])
    if not isinstance(timings, list):
        raise ConfigError("--record", str(path), "a regeneration record (its timings a list)")
    return [e for e in timings if isinstance(e, dict) and isinstance(e.get("task"), str)]


def record_sentence(entries: Sequence[dict[str, Any]], page_own_wall_s: float, page_runs: int) -> str:
    """What the page says about the timed regenerations: each task's measured wall-clock, and the
    whole page's extrapolated from it (``page_own_wall_s``: the page's stored runs' own wall-clock
    summed, s; ``page_runs``: how many). Empty when there is none."""
    parts = []
    for e in entries:
        load = [x[0] for x in (e.get("load_start"), e.get("load_end")) if x]
        same = e["identical"] == e["runs"]
        differing = e.get("differing", {})
        fields = ", ".join(
            f"`{k}` ({n}{': ' + WHY[k] if k in WHY else ''})" for k, n in sorted(differing.items())
        )
        scored = [f"`{k}`" for k in SCORED if k not in differing]
        verdict = "identical in every field" if same else f"identical in every field but {fields}"
        if scored and not same:
            verdict += (
                f"; the fields the scores are computed from ({', '.join(scored)}) identical in every run"
            )
        text = (
            f"`{e['task']}`'s {e['runs']} runs regenerated from scratch by `{e['command']}` "
            f"({e.get('jobs', 1)} job(s), the committed plan cache, code `{str(e['commit'])[:12]}`) took "
            f"{e['wall_time_s'] / 60:.1f} min end to end"
            + (f" at 1-minute load {min(load):.1f} to {max(load):.1f} at its start and end" if load else "")
            + f"; their results against the stored runs': {verdict}"
        )
        stored = float(e.get("stored_runs_own_wall_s") or 0.0)
        if stored > 0 and page_own_wall_s > 0:
            ratio = e["wall_time_s"] / stored
            text += (
                f". Extrapolated, not measured: the page's {page_runs} runs at that task's ratio of "
                f"measured to stored own wall-clock ({ratio:.2f}) would take about "
                f"{ratio * page_own_wall_s / 3600:.1f} h on this machine at that load"
            )
        parts.append(text)
    if not parts:
        return ""
    return (
        f"Timed regeneration ({RECORD_FILE} in the run directory, "
        "`python -m uavrl.experiments.board.regen`): " + "; ".join(parts) + "."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    from uavrl.experiments.commands.common import Parser, path_arg

    p = Parser(prog="python -m uavrl.experiments.board.regen", description=__doc__)
    p.add_argument("--scratch", type=path_arg, required=True, help="the scratch run directory")
    p.add_argument("--out", type=path_arg, required=True, help="the page's run directory")
    p.add_argument("--task", required=True, help="the task regenerated")
    p.add_argument("--command", default=None, help="the command that wrote --scratch (default: its report's)")
    p.add_argument("--record", action="store_true", help=f"keep the outcome in OUT/{RECORD_FILE}")
    args = p.parse_args(argv)
    task = get_task(args.task).id
    for flag, where in (("--scratch", args.scratch), ("--out", args.out)):
        if not (where / RUNS_DIR / task).is_dir():
            raise ConfigError(flag, str(where), f"a leaderboard run directory holding runs of {task}")
    command = args.command or _report_command(args.scratch)
    entry = timing_entry(args.scratch, args.out, task, command)
    print(record_sentence([entry], 0.0, 0))
    for field, n in sorted(entry["differing"].items()):
        print(f"  {field}: differs in {n} of {entry['runs']} runs")
    if args.record:
        print(f"recorded in {record(args.out, entry)}")
    return 0


def _report_command(scratch: Path) -> str:
    """The command the scratch directory's page states (its ``report/leaderboard/scores.json``)."""
    path = Path(scratch) / "report" / "leaderboard" / "scores.json"
    try:
        return str(read_json(path, "leaderboard scores", dict)["command"])
    except (KeyError, TypeError) as exc:
        raise ConfigError("--command", str(path), "a page's scores.json naming its command") from exc


if __name__ == "__main__":
    run_module(main)
