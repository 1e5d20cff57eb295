"""The stored UAV counts behind the standard splits: ``python -m uavrl.tasks.uav_counts`` rewrites them.

:func:`uavrl.tasks.registry.held_out_split` keeps only the layouts whose deployment has the UAV
count of the task's first evaluation layout, so computing a split plans the deployment (BIRCH
clustering of the layout's UEs) of every layout it visits: about 70 per task, 0.5-2 s per task with
a core to itself and tens of seconds on a loaded machine, in every process that renders a page.
:data:`uavrl.tasks.registry.UAV_COUNTS_FILE` keeps those counts by task hash (a changed task is
another hash, so its counts are planned again); the test of this module plans every visited
layout of every registered task again and checks the file against them.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from uavrl.core.io import atomic_write_text
from uavrl.tasks.registry import UAV_COUNTS_FILE, TaskSpec, planned_uav_count, split_with_counts, tasks


def planned_counts(task: TaskSpec) -> dict[int, int]:
    """Every layout :func:`uavrl.tasks.registry.held_out_split` visits for ``task`` (with and
    without ``fixed_n_uavs``) and its deployment's UAV count, planned now (the stored file unread)."""
    counts: dict[int, int] = {}

    def count(layout: int) -> int:
        if layout not in counts:
            counts[layout] = planned_uav_count(task, layout)
        return counts[layout]

    for fixed in (True, False):
        split_with_counts(task, count, fixed)
    return dict(sorted(counts.items()))


def counts_document(specs: Iterable[TaskSpec]) -> dict[str, dict[str, Any]]:
    """The file's entries for ``specs``: task hash -> the task's id and its planned counts."""
    entries = {
        t.spec_hash(): {"task": t.id, "counts": {str(k): v for k, v in planned_counts(t).items()}}
        for t in specs
    }
    return dict(sorted(entries.items(), key=lambda kv: str(kv[1]["task"])))


def write(path: Path = UAV_COUNTS_FILE) -> Path:
    """Plan every registered task's split again and write ``path`` (one task a line), atomically:
    a kill mid-write leaves the old file whole."""
    entries = counts_document(tasks().values())
    lines = [f" {json.dumps(k)}: {json.dumps(v, separators=(',', ':'))}" for k, v in entries.items()]
    atomic_write_text(path, '{"tasks": {\n' + ",\n".join(lines) + "\n}}\n")
    return Path(path)


if __name__ == "__main__":
    print(f"wrote {write()}")
