"""The fresh split normalised where its layouts are planned: a cell is normalised only when every one
of its fresh layouts has the reference plan in the plan cache, else it says raw (never mixed)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from uavrl.experiments.board import fresh_refs, page, scores
from uavrl.experiments.board.references import reference_key, write_references
from uavrl.experiments.board.runs import BoardRun
from uavrl.experiments.leaderboard import fresh_best

from uavrl.tasks.registry import get_task


def _result(values: dict[int, list[float]], hover: dict[int, float]) -> dict:
    return {
        "fresh": {
            "split_seed": 7,
            "layouts": {str(k): v for k, v in values.items()},
            "hover": {str(k): h for k, h in hover.items()},
        }
    }


def _spec(seed: int = 0) -> BoardRun:
    return BoardRun("t-v1", "h", "a", "a", seed, None, (1,), "episodes", (1,), 1)


def test_a_fresh_row_is_normalised_against_its_own_planner_and_hovering() -> None:
    result = _result({5000: [0.5, 0.7], 5001: [0.4]}, {5000: 0.2, 5001: 0.3})
    best = {5000: 0.8}.get  # 5001 unplanned
    rows = {r["layout"]: r for r in scores.fresh_run_rows(_spec(), result, best)}
    assert rows[5000]["coverage"] == pytest.approx(0.6) and rows[5000]["planner"] == 0.8
    assert rows[5000]["score"] == pytest.approx((0.6 - 0.2) / (0.8 - 0.2))  # by hand: 2/3
    assert math.isnan(rows[5001]["score"]) and math.isnan(rows[5001]["planner"])
    assert all(math.isnan(r["score"]) for r in scores.fresh_run_rows(_spec(), result))


def test_a_cell_is_normalised_only_when_every_fresh_layout_is_planned() -> None:
    hover = {k: 0.2 for k in range(5000, 5004)}
    planned = {k: 0.8 for k in range(5000, 5004)}
    full = scores.fresh_run_rows(_spec(), _result({k: [0.5] for k in hover}, hover), planned.get)
    part = scores.fresh_run_rows(
        _spec(), _result({k: [0.5] for k in hover}, hover), {5000: 0.8, 5001: 0.8}.get
    )
    got = scores.fresh_summary({"full": full, "part": part})
    assert got["full"]["normalised"] and got["full"]["planned"] == 4
    assert got["full"]["score_iqm"] == pytest.approx(0.5)  # (0.5 - 0.2) / (0.8 - 0.2) on each
    assert not got["part"]["normalised"] and got["part"]["planned"] == 2 and "score_iqm" not in got["part"]
    assert got["part"]["iqm"] == pytest.approx(0.5)  # the raw coverage is there either way
    task = get_task("paper-voice-v1")
    summaries = {
        task.id: {"full": {"coverage_iqm": 0.55, "iqm": 0.6}, "part": {"coverage_iqm": 0.5, "iqm": 0.4}}
    }
    lines = page._fresh([task], summaries, {task.id: got})
    (full_line,) = [x for x in lines if "| full |" in x]
    (part_line,) = [x for x in lines if "| part |" in x]
    assert full_line.endswith("| 0.60 | 0.50 [0.50, 0.50] |")
    assert part_line.endswith("| 0.40 | raw (2 of 4 layouts planned) |")
    raw = page._fresh([task], summaries, {task.id: {"part": got["part"]}})
    assert raw[-1] == "Normalised fresh cells: 0 of 1: every cell is raw coverage only."
    assert (
        lines[-1] == "Normalised fresh cells: 1 of 2; some cells of `paper-voice-v1`. "
        "Every other cell is raw coverage only."
    )


def test_fresh_best_reads_the_plan_cache_and_never_plans(tmp_path) -> None:
    task = get_task("paper-voice-v1")
    entry = {
        "planner": 0.9,
        "circle": 0.6,
        "bound": 1.0,
        "positions": [[0, 0, 0]],
        "n_uavs": 1,
        "seconds": 1.0,
    }
    best = fresh_best(task, {reference_key(task, 5000): entry})
    assert best(5000) == 0.9 and best(5001) is None
    dynamic = get_task("mobile-v1")
    assert fresh_best(dynamic, {reference_key(dynamic, 5000): entry})(5000) is None


def test_fresh_refs_plans_the_stored_runs_fresh_layouts_once(tmp_path, capsys) -> None:
    task = get_task("paper-1level-v1")
    layout = 4242  # a layout of no split
    run = tmp_path / "out" / "runs" / task.id / "a" / "seed0"
    run.mkdir(parents=True)
    (run / "result.json").write_text(json.dumps(_result({layout: [0.5]}, {layout: 0.1})))
    docs = tmp_path / "docs"
    (docs / "leaderboard").mkdir(parents=True)
    write_references(docs / "leaderboard" / "references.json", {})
    assert fresh_refs.fresh_layouts(tmp_path / "out", task) == [layout]
    assert fresh_refs.main(["--out", str(tmp_path / "out"), "--docs", str(docs), "--tasks", task.id]) == 0
    cache = json.loads((docs / "leaderboard" / "references.json").read_text())
    entry = cache[reference_key(task, layout)]
    assert 0.0 <= entry["circle"] <= entry["planner"] <= 1.0 and np.isfinite(entry["seconds"])
    assert f"fresh layout {layout}" in capsys.readouterr().out
    assert fresh_refs.plan_fresh(tmp_path / "out", docs, [task]) == {}  # cached: nothing planned again


def test_fresh_refs_names_an_unreadable_run_result_it_skips(tmp_path, capsys) -> None:
    """A run result that cannot be read is skipped (the board redoes that run on new layouts), in
    one line on stderr naming the file; the readable runs' layouts are still planned."""
    task = get_task("paper-1level-v1")
    layout = 4243  # a layout of no split
    good = tmp_path / "out" / "runs" / task.id / "a" / "seed0"
    bad = tmp_path / "out" / "runs" / task.id / "a" / "seed1"
    good.mkdir(parents=True)
    bad.mkdir(parents=True)
    (good / "result.json").write_text(json.dumps(_result({layout: [0.5]}, {layout: 0.1})))
    (bad / "result.json").write_text('{"fresh": {"layouts": {"4244"')  # cut short by a kill
    docs = tmp_path / "docs"
    (docs / "leaderboard").mkdir(parents=True)
    write_references(docs / "leaderboard" / "references.json", {})
    skipped: list = []
    assert fresh_refs.fresh_layouts(tmp_path / "out", task, skipped) == [layout]
    assert skipped == [bad / "result.json"]
    assert fresh_refs.main(["--out", str(tmp_path / "out"), "--docs", str(docs), "--tasks", task.id]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"{bad / 'result.json'}: unreadable run result, skipped (its fresh layouts are not planned)"
    ]
    cache = json.loads((docs / "leaderboard" / "references.json").read_text())
    assert reference_key(task, layout) in cache and reference_key(task, 4244) not in cache


def test_fresh_refs_plans_the_cells_with_fewest_layouts_left_first(tmp_path) -> None:
    """Cell by cell, the cell with the fewest unplanned layouts first: a stopped call leaves the most
    cells whole (each is normalised only when all its layouts are planned), not a part of each."""
    task = get_task("paper-1level-v1")
    for agent, seed, layouts in (("a", 0, [90, 10]), ("a", 1, [50, 10]), ("b", 0, [20, 95])):
        run = tmp_path / "runs" / task.id / agent / f"seed{seed}"
        run.mkdir(parents=True)
        body = _result({k: [0.5] for k in layouts}, {k: 0.1 for k in layouts})
        (run / "result.json").write_text(json.dumps(body))
    cells = fresh_refs.cell_layouts(tmp_path, task)
    assert cells == {"a": [10, 50, 90], "b": [20, 95]}
    assert fresh_refs.fresh_layouts(tmp_path, task) == [10, 50, 90, 20, 95]
    assert fresh_refs.planning_order(cells, lambda k: False) == [20, 95, 10, 50, 90]
    assert fresh_refs.planning_order(cells, lambda k: k in (10, 50)) == [90, 20, 95]  # a: 1 left
