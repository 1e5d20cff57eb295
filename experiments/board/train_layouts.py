"""What each cell's training saw: how many training layouts its runs played and whether any of them
is a layout the cell is scored on, read from the stored runs.

A run's result records ``train_layouts_seen``. Runs stored since that field was widened also record
``train_layouts_from``: ``batch copies`` (every layout the batch copies played: what a batched
learner trained on) or ``lone view`` (the lone simulator's layouts: an agent without batch
copies). A run without ``train_layouts_from`` is an older run: its ``train_layouts_seen`` is the
lone view's layouts only, which a batched learner never trains on, so the page says that the count
is not what its batch copies played. The evaluation layouts checked against are the run's
manifest's (its spec's held-out ``eval_layouts``) and the fresh layouts its result records.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

OLDER = "older run"
"""The source of a run's count where its result has no ``train_layouts_from``."""


def run_layouts(spec: Any, result: dict[str, Any]) -> dict[str, Any]:
    """One run's training layouts: ``seen`` (how many), ``pool`` (its training pool's size; 0 on a
    one-layout run), ``from`` (:data:`OLDER` where the result does not say), ``evaluated`` (those
    of them that are also a layout the run is scored on, held-out or fresh; sorted) and
    ``pool_evaluated`` (the layouts of its training pool it is scored on: what an older run's
    unrecorded batch copies could have played at most)."""
    seen = {int(x) for x in result.get("train_layouts_seen") or [] if isinstance(x, int)}
    fresh = result.get("fresh") if isinstance(result.get("fresh"), dict) else {}
    layouts = fresh.get("layouts") if isinstance(fresh.get("layouts"), dict) else {}
    scored = {int(x) for x in spec.eval_layouts} | {int(k) for k in layouts if str(k).isdigit()}
    return {
        "seen": len(seen),
        "pool": len(spec.train_pool or ()),
        "from": str(result.get("train_layouts_from") or OLDER),
        "evaluated": sorted(seen & scored),
        "pool_evaluated": sorted({int(x) for x in spec.train_pool or ()} & scored),
    }


def cell_layouts(done: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per task and agent label, over the cell's finished runs (``done``: :func:`.sweep.run`'s
    rows; failed runs left out): ``runs``, ``seen_min`` / ``seen_max`` (training layouts a run
    saw), ``pool`` (the largest training pool), ``from`` (the sources, sorted, :func:`run_layouts`),
    ``evaluated`` (every layout a run both trained and was scored on; [] is the expected) and
    ``pool_evaluated`` (every training pool layout a run was scored on)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for d in done:
        if "failed" in d["result"]:
            continue
        spec, one = d["spec"], run_layouts(d["spec"], d["result"])
        cell = out.setdefault(spec.task, {}).get(spec.label)
        if cell is None:
            cell = {"runs": 0, "seen_min": one["seen"], "seen_max": one["seen"], "pool": 0, "from": []}
            cell["evaluated"], cell["pool_evaluated"] = [], []
            out[spec.task][spec.label] = cell
        cell["runs"] += 1
        cell["seen_min"] = min(cell["seen_min"], one["seen"])
        cell["seen_max"] = max(cell["seen_max"], one["seen"])
        cell["pool"] = max(cell["pool"], one["pool"])
        cell["from"] = sorted({*cell["from"], one["from"]})
        cell["evaluated"] = sorted({*cell["evaluated"], *one["evaluated"]})
        cell["pool_evaluated"] = sorted({*cell["pool_evaluated"], *one["pool_evaluated"]})
    return out


def seen_text(cell: dict[str, Any] | None) -> tuple[str, str]:
    """(training layouts seen, whether any is scored) as the page writes them; ("", "") for none."""
    if not cell:
        return "", ""
    low, high = cell["seen_min"], cell["seen_max"]
    count = f"{low}" if low == high else f"{low}-{high}"
    if cell["pool"]:
        count += f" of {cell['pool']}"
    sources = ["older runs: only the lone view's recorded" if s == OLDER else s for s in cell["from"]]
    seen = f"{count} ({'; '.join(sources)})"
    evaluated = cell["evaluated"]
    if evaluated:
        return seen, "yes: " + ", ".join(str(x) for x in evaluated)
    if OLDER not in cell["from"]:
        return seen, "none"
    if cell["pool"] and not cell.get("pool_evaluated"):  # the copies drew from the pool alone
        return seen, "none recorded; none in the training pool"
    return seen, "none recorded"
