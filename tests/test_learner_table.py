"""``learner_table``: the normalised score of several learner studies at fixed budgets, recomputed
from the reference and hovering values each study stored; checked against values computed by hand."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments import learner_table as lt

from uavrl.core.errors import ConfigError

PLANNER = {"1": 0.8, "2": 0.6, "3": 0.9, "4": 0.5}
HOVER = {"1/0": 0.2, "2/0": 0.2, "3/0": 0.3, "4/0": 0.1}


def study(tmp_path, name="a.json", **extra):
    """A study of seed 0 on layouts 1-4: untrained, 100 episodes (90,000 transitions), 1,000
    episodes (900,000 transitions)."""
    # normalised at 1,000 episodes, by hand: (0.5-0.2)/0.6 = 0.5, (0.3-0.2)/0.4 = 0.25,
    # (0.9-0.3)/0.6 = 1.0, (0.1-0.1)/0.4 = 0.0
    final = {"1": 0.5, "2": 0.3, "3": 0.9, "4": 0.1}
    early = {"1": 0.2, "2": 0.2, "3": 0.3, "4": 0.1}  # every one hovering's: 0
    curve = [
        {"episodes": 0, "uav_transitions": 0, "train_seconds": 0.0, "layouts": early},
        {"episodes": 100, "uav_transitions": 90_000, "train_seconds": 10.0, "layouts": early},
        {"episodes": 1000, "uav_transitions": 900_000, "train_seconds": 95.0, "layouts": final},
    ]
    circle = {"1": 0.65, "2": 0.4, "3": 0.6, "4": 0.3}  # 0.75, 0.5, 0.5, 0.5
    record = {
        "task": "paper-rate-v1",
        "agent": "ppo_batch",
        "command": "python -m uavrl.experiments.learner_results --task paper-rate-v1",
        "runs": [{"seed": 0, "curve": curve, "agent": final, "circle": circle}],
        "summary": {"normalised": {"planner": PLANNER, "hover": HOVER}},
        "wall_seconds": 180.0,
        **extra,
    }
    path = tmp_path / name
    path.write_text(json.dumps(record))
    return path


def test_each_budget_takes_the_last_evaluation_within_it(tmp_path):
    r = lt.row(lt.read_study(study(tmp_path)), [1e5, 1e6, 1e3])
    # IQM of four values drops the lowest and the highest: (0.25 + 0.5) / 2
    assert r["budgets"]["1e+06"]["iqm"] == pytest.approx(0.375)
    assert r["budgets"]["1e+06"]["uav_transitions"] == 900_000
    assert r["budgets"]["100000"]["iqm"] == pytest.approx(0.0)  # the 90,000 row, not the final
    assert r["budgets"]["1000"] is None  # only the untrained row fits: not a trained score
    assert r["circle"] == pytest.approx(0.5)  # IQM of 0.75, 0.5, 0.5, 0.5
    assert r["train_seconds"] == 95.0 and r["last_transitions"] == 900_000
    assert r["agent"] == "ppo_batch"  # no parameters: the bare name
    named = lt.row(lt.read_study(study(tmp_path, "b.json", params={"prior_kl": 1, "centre_prior": 3})), [1e6])
    assert named["agent"] == "ppo_batch (centre_prior=3, prior_kl=1)"


def test_the_page_has_one_row_a_cell_per_budget_and_the_command(tmp_path):
    page = tmp_path / "table.md"
    assert lt.main([str(study(tmp_path)), "--budgets", "1e5,1e6", "--md", str(page)]) == 0
    text = page.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| paper-rate-v1"))
    assert "| 0.375 [" in row and "at 0.90M, 95 s |" in row and "| 0.500 |" in row and "3.0 min" in row
    assert "learner_results --task paper-rate-v1" in text


def test_a_study_without_the_normalised_values_is_refused_and_nothing_written(tmp_path):
    good = study(tmp_path)
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps({"task": "x", "runs": [], "summary": {}}))
    page = tmp_path / "t.md"
    with pytest.raises(ConfigError) as err:
        lt.main([str(good), str(bad), "--md", str(page)])
    assert "--normalise" in str(err.value) and not page.exists()
    with pytest.raises(ConfigError):
        lt.main([str(good), "--md", str(good)])
    assert json.loads(good.read_text())["task"] == "paper-rate-v1"


@pytest.mark.parametrize("text", ["1e6,1e5", "0,1e6", "x", "1e5,1e5", "nan"])
def test_bad_budgets_are_refused(text):
    with pytest.raises(ConfigError) as err:
        lt._budgets(text)
    assert "--budgets" in str(err.value)


def _bad(record):
    r = record["runs"][0]
    return {
        "no runs": lambda: record.__setitem__("runs", []),
        "runs not a list": lambda: record.__setitem__("runs", 5),
        "a run not an object": lambda: record.__setitem__("runs", [1]),
        "empty curve": lambda: r.__setitem__("curve", []),
        "no seed": lambda: r.pop("seed"),
        "transitions a string": lambda: r["curve"][1].__setitem__("uav_transitions", "a"),
        "transitions missing": lambda: r["curve"][1].pop("uav_transitions"),
        "score NaN": lambda: r["curve"][2]["layouts"].__setitem__("1", float("nan")),
        "no layouts": lambda: r["curve"][2].pop("layouts"),
        "no circle": lambda: r.pop("circle"),
        "hover of a pair missing": lambda: record["summary"]["normalised"]["hover"].pop("3/0"),
        "reference of a layout missing": lambda: record["summary"]["normalised"]["planner"].pop("2"),
        "hover a string": lambda: record["summary"]["normalised"]["hover"].__setitem__("1/0", "x"),
        "summary a list": lambda: record.__setitem__("summary", [1]),
        "wall_seconds a string": lambda: record.__setitem__("wall_seconds", "abc"),
        "no task": lambda: record.pop("task"),
    }


@pytest.mark.parametrize("case", list(_bad({"runs": [{"curve": [{}, {}, {"layouts": {}}]}], "summary": {}})))
def test_a_damaged_study_is_refused_in_one_line_and_nothing_written(tmp_path, case):
    """Every field the table reads, damaged: one line naming the file (no traceback), and the
    page already written is kept."""
    path = study(tmp_path)
    record = json.loads(path.read_text())
    _bad(record)[case]()
    path.write_text(json.dumps(record))
    page = tmp_path / "t.md"
    page.write_text("kept")
    with pytest.raises(ConfigError) as err:
        lt.main([str(path), "--md", str(page)])
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    assert page.read_text() == "kept"
