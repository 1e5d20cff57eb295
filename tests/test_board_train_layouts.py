"""Per cell, the training layouts its runs saw and whether any is a layout they are scored on."""

from __future__ import annotations

from uavrl.experiments.board.html import track_table
from uavrl.experiments.board.runs import BoardRun
from uavrl.experiments.board.train_layouts import OLDER, cell_layouts, run_layouts, seen_text

from uavrl.tasks.registry import get_task


def _spec(seed: int, label: str = "ppo_batch") -> BoardRun:
    return BoardRun(
        "t-v1",
        "h",
        label,
        label,
        seed,
        None,
        (100, 101),
        "uav_steps",
        (10,),
        1,
        train_pool=(0, 1, 2, 3),
        fresh=2,
    )


def _done(seed: int, result: dict, label: str = "ppo_batch") -> dict:
    return {"spec": _spec(seed, label), "result": result, "manifest": {}}


def test_a_run_counts_its_layouts_and_names_those_it_is_scored_on() -> None:
    new = {"train_layouts_seen": [0, 1, 2, 3], "train_layouts_from": "batch copies"}
    want = {"seen": 4, "pool": 4, "from": "batch copies", "evaluated": [], "pool_evaluated": []}
    assert run_layouts(_spec(0), new) == want
    old = {"train_layouts_seen": [2]}  # an older run: no train_layouts_from
    assert run_layouts(_spec(0), old)["from"] == OLDER
    leaked = {"train_layouts_seen": [0, 101, 555], "fresh": {"layouts": {"555": [0.5], "7": [0.1]}}}
    assert run_layouts(_spec(0), leaked)["evaluated"] == [101, 555]  # held-out 101, fresh 555


def test_a_cell_gives_the_range_its_sources_and_the_page_says_which_are_older() -> None:
    done = [
        _done(0, {"train_layouts_seen": [0, 1, 2, 3], "train_layouts_from": "batch copies"}),
        _done(1, {"train_layouts_seen": [1]}),
        _done(2, {"failed": "refused"}),
        _done(0, {"train_layouts_seen": [3], "train_layouts_from": "lone view"}, "mec_hover"),
    ]
    cells = cell_layouts(done)
    ppo = cells["t-v1"]["ppo_batch"]
    assert (ppo["runs"], ppo["seen_min"], ppo["seen_max"], ppo["pool"]) == (2, 1, 4, 4)
    assert ppo["from"] == sorted(["batch copies", OLDER]) and ppo["evaluated"] == []
    seen, scored = seen_text(ppo)
    assert seen == "1-4 of 4 (batch copies; older runs: only the lone view's recorded)"
    assert scored == "none recorded; none in the training pool"  # the pool holds no scored layout
    assert seen_text(cells["t-v1"]["mec_hover"]) == ("1 of 4 (lone view)", "none")
    assert seen_text(None) == ("", "")
    cells["t-v1"]["mec_hover"]["evaluated"] = [101]
    assert seen_text(cells["t-v1"]["mec_hover"])[1] == "yes: 101"


def test_the_html_table_carries_the_count_and_the_overlap_per_row() -> None:
    task = get_task("paper-voice")
    seen = {
        task.id: {
            "ppo": {
                "runs": 3,
                "seen_min": 10,
                "seen_max": 10,
                "pool": 10,
                "from": ["batch copies"],
                "evaluated": [],
            }
        }
    }
    text = track_table(
        "standard", [(task, "ppo", {"iqm": 0.5, "low": 0.4, "high": 0.6, "runs": 3}, None)], seen
    )
    assert '<td data-value="10">10 of 10 (batch copies)</td><td data-value="0">none</td></tr>' in text
    bare = track_table("standard", [(task, "planner", None, None)], seen)
    assert '<td data-value=""></td><td data-value=""></td></tr>' in bare
