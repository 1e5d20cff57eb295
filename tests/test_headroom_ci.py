"""The headroom rule's confidence intervals (`uavrl.experiments.board.rule_ci`).

Each margin's CI is checked against values computed here independently: scipy's percentile
bootstrap of the per-layout margins (one seed per layout), a two-layout case whose bootstrap
distribution is known in closed form, and the mean of layout means written out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps
from uavrl.experiments.board import headroom as hr
from uavrl.experiments.board import rule_ci
from uavrl.experiments.board.held_reference import BASELINES, dynamic_verdict
from uavrl.experiments.stats import N_RESAMPLES

from uavrl.tasks.registry import get_task

TABLE = Path(__file__).resolve().parents[1] / "docs" / "headroom.json"


def _static_rows(margins_best, margins_hover=None, layouts=None):
    n = len(margins_best)
    hover_gap = margins_hover if margins_hover is not None else [0.3] * n
    return [
        {
            "task": "t",
            "layout": int(L),
            "planner": 0.7,
            "hover": 0.7 - h,
            "best_baseline": 0.7 - b,
            "circle_at_1bps": 0.9,
            "circle_at_threshold": 0.6,
            "targets": 200,
        }
        for L, b, h in zip(layouts or range(1000, 1000 + n), margins_best, hover_gap)
    ]


def test_one_seed_per_layout_is_scipys_percentile_bootstrap_of_the_layout_margins() -> None:
    m = np.array([0.12, 0.08, 0.15, 0.11, 0.07, 0.13, 0.10, 0.09, 0.14, 0.16, 0.05, 0.12])
    got = rule_ci.margin_ci(_static_rows(m), "planner", "best_baseline", seed=4)
    ref = sps.bootstrap(
        (m,), np.mean, n_resamples=N_RESAMPLES, method="percentile", random_state=np.random.default_rng(4)
    ).confidence_interval
    assert got["low"] == pytest.approx(ref.low, abs=1e-12)
    assert got["high"] == pytest.approx(ref.high, abs=1e-12)
    assert got["mean"] == pytest.approx(m.mean(), abs=1e-12)
    assert (got["layouts"], got["pairs"], got["seeds"]) == (12, 12, 1)


def test_two_layouts_give_the_closed_form_interval() -> None:
    # two layouts with margins a < b: a resample's mean is a, (a+b)/2 or b with probabilities
    # 1/4, 1/2, 1/4, so the 2.5th and 97.5th percentiles are a and b
    got = rule_ci.margin_ci(_static_rows([0.05, 0.25]), "planner", "best_baseline")
    assert (got["low"], got["high"]) == pytest.approx((0.05, 0.25), abs=1e-12)
    assert got["mean"] == pytest.approx(0.15, abs=1e-12)


def test_seeds_of_a_layout_are_averaged_before_the_layouts() -> None:
    rows = [
        {"layout": 1, "seed": 0, "held": 0.5, "hover": 0.5},
        {"layout": 1, "seed": 1, "held": 0.7, "hover": 0.5},
        {"layout": 2, "seed": 0, "held": 0.9, "hover": 0.5},
    ]
    got = rule_ci.margin_ci(rows, "held", "hover")
    assert got["mean"] == pytest.approx((0.1 + 0.4) / 2, abs=1e-12)  # not the row mean 0.2
    assert (got["layouts"], got["pairs"], got["seeds"]) == (2, 3, 2)
    # every resample's statistic lies between the smallest and largest layout mean reachable
    assert 0.0 <= got["low"] <= got["high"] <= 0.4


def test_one_layout_has_no_interval_and_is_never_meets() -> None:
    row = _static_rows([0.3], [0.5])
    v = hr.verdict(get_task("paper-voice-v1"), row)
    assert v["ranked"]
    assert v["ci"]["planner_minus_best_baseline"]["low"] is None
    assert v["at_ci"] == rule_ci.MEETS_FEW
    json.dumps(v, allow_nan=False)  # no NaN written to headroom.json


@pytest.mark.parametrize(
    ("low", "high", "ranked", "label", "within"),
    [
        (0.12, 0.2, True, rule_ci.MEETS, []),
        (0.09, 0.2, True, rule_ci.MEETS_WITHIN, ["b"]),
        (0.05, 0.11, False, rule_ci.FAILS_WITHIN, ["b"]),
        (0.05, 0.09, False, rule_ci.FAILS, []),
        (0.10, 0.2, True, rule_ci.MEETS, []),  # a lower bound on the threshold clears it
    ],
)
def test_ci_label_reads_each_bound_against_its_threshold(low, high, ranked, label, within) -> None:
    ci = {"a": {"low": 0.25, "high": 0.4, "layouts": 12}, "b": {"low": low, "high": high, "layouts": 12}}
    assert rule_ci.ci_label(ci, {"a": 0.2, "b": 0.1}, ranked) == (label, within)


def test_a_failing_part_without_a_ci_is_a_plain_fail() -> None:
    ci = {"a": {"low": 0.25, "high": 0.4, "layouts": 3}}
    assert rule_ci.ci_label(ci, {"a": 0.2}, False, other_fails=True)[0] == rule_ci.FAILS


@pytest.mark.parametrize(("ranked", "label"), [(True, rule_ci.MEETS_FEW), (False, rule_ci.FAILS_FEW)])
def test_fewer_than_five_layouts_are_too_few_to_read_a_ci(ranked, label) -> None:
    ci = {"a": {"low": 0.25, "high": 0.4, "layouts": 4}}
    assert rule_ci.ci_label(ci, {"a": 0.2}, ranked)[0] == label
    if not ranked:  # below its threshold at the upper bound: a plain fail, however few the layouts
        assert rule_ci.ci_label(ci, {"a": 0.5}, ranked)[0] == rule_ci.FAILS


def test_the_static_verdict_carries_the_cis_and_keeps_the_means_decision() -> None:
    # margins over the best baseline 0.14, 0.06 on 8 layouts: mean 0.10 meets, the CI does not
    rows = _static_rows([0.14, 0.06] * 4)
    v = hr.verdict(get_task("paper-voice-v1"), rows)
    assert v["ranked"] and v["planner_minus_best_baseline"] == pytest.approx(0.10)
    c = v["ci"]["planner_minus_best_baseline"]
    assert c["low"] < 0.1 < c["high"]
    assert v["at_ci"] == rule_ci.MEETS_WITHIN and v["within_ci"] == ["planner_minus_best_baseline"]
    assert v["ci"]["radio_gap"]["low"] == pytest.approx(0.3)  # every layout 0.3: a point
    assert hr.at_ci(v) == "meets (mean), within CI (planner - best)"


def test_the_dynamic_verdict_bootstraps_the_held_reference_over_the_best_baseline() -> None:
    rng = np.random.default_rng(1)
    rows = []
    for L in range(12):
        base = {b: float(rng.uniform(0.4, 0.6)) for b in BASELINES}
        rows.append({"layout": 1000 + L, "seed": 0, "held": 0.75, "hover": 0.5, **base})
    v = dynamic_verdict(rows, hr.RULE)
    margins = np.array([0.75 - max(r[b] for b in BASELINES) for r in rows])
    ref = sps.bootstrap(
        (margins,),
        np.mean,
        n_resamples=N_RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(0),
    ).confidence_interval
    c = v["ci"]["held_minus_best_baseline"]
    assert (c["low"], c["high"]) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert v["ci"]["held_minus_hover"]["low"] == pytest.approx(0.25)


def test_every_committed_verdict_has_its_ci_recomputed_from_its_rows() -> None:
    table = json.loads(TABLE.read_text())
    for sec in (table, table["standard"]):
        for r in sec["static"]:
            if r["rows"]:
                assert r["verdict"] == hr.verdict(get_task(r["task"]), r["rows"]), r["task"]
        for tid, h in sec["dynamic"].items():
            if h["rows"]:
                assert h["verdict"] == dynamic_verdict(h["rows"], hr.RULE), tid
                assert "at_ci" in h["verdict"]


def test_tables_only_rewrites_from_the_rows_and_refuses_a_measuring_flag(tmp_path, capsys) -> None:
    from uavrl.experiments.cli import main

    task = get_task("paper-voice-v1")
    rows = _static_rows([0.14, 0.06] * 4)
    v = hr.verdict(task, rows)
    stale = {k: v[k] for k in v if k not in ("ci", "at_ci", "within_ci")}  # as written before
    table = {"static": [{"task": task.id, "layouts": [], "rows": rows, "mean": {}, "verdict": stale}]}
    for k in (
        "planner",
        "hover",
        "best_baseline",
        "circle",
        "greedy",
        "circle_at_threshold",
        "circle_at_1bps",
    ):
        table["static"][0]["mean"][k] = float(np.mean([r.get(k, 0.5) for r in rows]))
    table["dynamic"] = {}
    (tmp_path / "headroom.json").write_text(json.dumps(table))
    assert main(["headroom", "--tables-only", "--out", str(tmp_path)]) == 0
    written = json.loads((tmp_path / "headroom.json").read_text())
    assert written["static"][0]["verdict"] == v
    assert "meets (mean), within CI (planner - best)" in (tmp_path / "headroom.md").read_text()
    before = (tmp_path / "headroom.json").read_bytes()
    assert main(["headroom", "--tables-only", "--tasks", task.id, "--out", str(tmp_path)]) != 0
    assert "--tables-only" in capsys.readouterr().err
    assert (tmp_path / "headroom.json").read_bytes() == before


@pytest.mark.parametrize("flags", [["--no-bounds"], ["--split", "standard"]])
def test_tables_only_refuses_a_flag_it_would_ignore(tmp_path, capsys, flags) -> None:
    """``--no-bounds`` and ``--split standard`` change nothing a rewrite does (it rewrites both
    sections and searches no bound): refused in one line, the file untouched."""
    from uavrl.experiments.cli import main

    (tmp_path / "headroom.json").write_text(json.dumps({"static": [], "dynamic": {}}))
    before = (tmp_path / "headroom.json").read_bytes()
    assert main(["headroom", "--tables-only", *flags, "--out", str(tmp_path)]) == 2
    assert f"with {flags[0]}" in capsys.readouterr().err
    assert (tmp_path / "headroom.json").read_bytes() == before


@pytest.mark.parametrize("damage", ["static_junk", "static_str", "standard_junk", "dynamic_junk"])
def test_tables_only_refuses_rows_the_rule_cannot_read_and_writes_nothing(tmp_path, capsys, damage) -> None:
    """A stored table whose rows render but lack a score the rule reads (or are not rows at all):
    one line naming the table, no traceback, and neither headroom.json nor headroom.md rewritten."""
    from uavrl.experiments.cli import main

    task = get_task("paper-voice-v1")
    good = {"task": task.id, "layouts": [], "rows": _static_rows([0.14, 0.06] * 4), "mean": {}, "verdict": {}}
    table: dict = {"static": [dict(good)], "dynamic": {}}
    if damage == "static_junk":
        table["static"][0]["rows"] = [{"x": 1}]
    elif damage == "static_str":
        table["static"][0]["rows"] = "abc"
    elif damage == "standard_junk":
        table["standard"] = {"static": [{**good, "rows": [{}]}], "dynamic": {}, "commands": []}
    else:
        table["dynamic"] = {"mobile-v2": {"rows": [{"x": 1}], "min": {}, "verdict": {}}}
    (tmp_path / "headroom.json").write_text(json.dumps(table))
    (tmp_path / "headroom.md").write_text("the page as it was\n")
    before = (tmp_path / "headroom.json").read_bytes()
    assert main(["headroom", "--tables-only", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "nothing written" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "headroom.json").read_bytes() == before
    assert (tmp_path / "headroom.md").read_text() == "the page as it was\n"
