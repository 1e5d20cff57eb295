"""The page's certified-bound row and its headroom column: read from the bound cache and from
``docs/headroom.json``'s sections, never computed by the page."""

from __future__ import annotations

import json

from uavrl.experiments import leaderboard
from uavrl.experiments.board import page
from uavrl.experiments.board.certified import bound_key

from uavrl.tasks.registry import get_task


def _entry(served: int, targets: int = 200) -> dict:
    return {
        "complete": True, "coverage": served / targets, "found": 0, "interference_free": targets,
        "known": 0, "propagations": 0, "seconds": 1.0, "served": served, "splits": 0, "targets": targets,
    }  # fmt: skip


def _refs(layouts: list[int]) -> leaderboard.TaskRefs:
    pairs = [(L, s) for L in layouts for s in (0, 1)]
    refs = {L: {"planner": 0.6} for L in layouts}
    return leaderboard.TaskRefs(layouts, refs, {p: 0.4 for p in pairs}, {p: 0.6 for p in pairs}, None)


def test_the_certified_row_is_the_bound_in_score_units_only_where_every_layout_has_one(tmp_path) -> None:
    task = get_task("paper-voice-v1")
    (tmp_path / "leaderboard").mkdir()
    bounds = {bound_key(task, 1000): _entry(140), bound_key(task, 1005): _entry(130)}
    (tmp_path / "leaderboard" / "bounds.json").write_text(json.dumps(bounds))
    rows = leaderboard.certified_rows(task, _refs([1000, 1005]), tmp_path)
    assert [(r["layout"], r["seed"]) for r in rows] == [(1000, 0), (1000, 1), (1005, 0), (1005, 1)]
    # (0.70 - 0.40) / (0.60 - 0.40) = 1.5 and (0.65 - 0.40) / 0.20 = 1.25, by hand
    assert [round(r["score"], 12) for r in rows] == [1.5, 1.5, 1.25, 1.25]
    assert rows[0]["coverage"] == 0.7 and rows[0]["episodes"] == [0.7]
    assert leaderboard.certified_rows(task, _refs([1000, 1005, 1009]), tmp_path) == []  # 1009: none
    dynamic = _refs([1000])
    dynamic.dyn = {}
    assert leaderboard.certified_rows(task, dynamic, tmp_path) == []


def test_the_measured_headroom_is_read_from_the_split_the_page_scores(tmp_path) -> None:
    static = {"task": "a-v1", "verdict": {"planner_minus_hover": 0.3, "planner_minus_best_baseline": 0.12,
                                          "ranked": True, "fails": []}}  # fmt: skip
    dynamic = {"verdict": {"held_minus_hover": 0.25, "held_minus_best_baseline": 0.06, "ranked": False,
                           "fails": ["held - best baseline"]}}  # fmt: skip
    other = {"task": "a-v1", "verdict": {"planner_minus_hover": 0.9, "ranked": True}}
    path = tmp_path / "headroom.json"
    path.write_text(
        json.dumps(
            {"static": [other], "dynamic": {}, "standard": {"static": [static], "dynamic": {"b-v1": dynamic}}}
        )
    )
    on_eval = page.measured_headroom(path)
    on_standard = page.measured_headroom(path, split="standard")
    assert on_eval == {"a-v1": other["verdict"]}
    assert set(on_standard) == {"a-v1", "b-v1"}
    assert page._measured(on_standard["a-v1"]) == "0.300, 0.120 (meets the rule)"
    assert page._measured(on_standard["b-v1"]) == "0.250, 0.060 (fails: held - best baseline)"
    assert page.measured_headroom(tmp_path / "absent.json", split="standard") == {}
    with_ci = {
        **static["verdict"],
        "ci": {
            "planner_minus_hover": {"low": 0.25, "high": 0.35},
            "planner_minus_best_baseline": {"low": 0.09, "high": 0.15},
        },
        "at_ci": "meets (mean), within CI",
        "within_ci": ["planner_minus_best_baseline"],
    }  # fmt: skip
    assert page._measured(with_ci) == (
        "0.300 [0.250, 0.350], 0.120 [0.090, 0.150] (meets the rule; at the 95% CI: meets (mean), within CI"
        " (planner - best))"
    )


def test_certified_minus_planner_is_over_the_same_layouts() -> None:
    refs = {1000: {"planner": 0.6}, 1005: {"planner": 0.5}}
    assert page._to_optimum(0.58, refs) == "0.030"  # 0.58 - (0.6 + 0.5) / 2
    assert page._to_optimum(float("nan"), refs) == "n/a"
    assert page._to_optimum(0.58, {1000: {"planner": 0.6}, 1005: {}}) == "n/a"
