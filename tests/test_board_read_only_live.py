"""A read-only re-render (``--read-only --resume``) reads a run directory while another sweep may
still be running in it: it must leave that sweep's staging folders alone (a live run writes its
files in ``.NAME.partial-PID`` and renames it into place when its manifest is written)."""

from __future__ import annotations

import os

from uavrl.experiments.board import sweep
from uavrl.experiments.board.runs import cell_runs, execute

from uavrl.tasks.registry import get_task


def test_a_read_only_sweep_leaves_a_live_runs_staging_folder_alone(tmp_path) -> None:
    task = get_task("paper-1level")
    specs = cell_runs(task, "mec_hover", task.eval_layouts[:1], "episodes", (1,))
    root = tmp_path / sweep.RUNS_DIR
    execute(specs[0], root)
    live = cell_runs(task, "mec_hover", task.eval_layouts[1:2], "episodes", (1,))[0].directory(root)
    staging = live.parent / f".{live.name}.partial-{os.getpid()}"
    staging.mkdir(parents=True)
    (staging / "result.json").write_text("{}")  # another sweep's run, half written
    rows = sweep.run(specs, tmp_path, read_only=True, show_progress=False)
    assert [r["spec"] for r in rows] == specs
    assert (staging / "result.json").read_text() == "{}"  # still there for its writer to rename
