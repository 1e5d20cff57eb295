"""Time-to-score: training stops at the first greedy evaluation at the circle centres' score, and
the page says 'not within' the budget where none reached it."""

from __future__ import annotations

from pathlib import Path

import pytest
from uavrl.experiments import time_to_score as tts

from uavrl.tasks.registry import get_task


def _fake_scores(monkeypatch, means):
    seq = iter(means)
    monkeypatch.setattr(tts, "score_circle", lambda task, sims: dict.fromkeys(sims, 0.6))
    monkeypatch.setattr(tts, "score", lambda agent, task, sims: dict.fromkeys(sims, next(seq)))


def test_training_stops_at_the_first_evaluation_at_the_circle_centres(monkeypatch):
    task = get_task("paper-voice-v1")
    _fake_scores(monkeypatch, [0.1, 0.5, 0.6, 0.9])
    row = tts.time_to_score(task, "random_walk", task.eval_layouts[0], 0, episodes=10, every=2)
    assert [c["episodes"] for c in row["curve"]] == [2, 4, 6]  # 0.6 >= 0.6 at the third; no fourth
    assert row["first"]["episodes"] == 6 and row["first"]["mean"] == 0.6
    assert row["first"]["uav_transitions"] > 0
    _fake_scores(monkeypatch, [0.1, 0.2])
    missed = tts.time_to_score(task, "random_walk", task.eval_layouts[0], 0, episodes=4, every=2)
    assert missed["first"] is None and len(missed["curve"]) == 2
    lines = tts.page(task, [row, missed], "python -m uavrl.experiments.time_to_score ...", 4, "load")
    table = [line for line in lines if line.startswith("| `random_walk` |")]
    assert "| 6 |" in table[0] and "not within 4 episodes (best 0.200)" in table[1]


def test_the_best_minus_the_circle_centres_has_both_cis_on_a_hand_computed_case():
    """Three layouts, best evaluations minus the circle centres 0, +0.03 and +0.06 (one seed):
    each CI draws three values with replacement, all three on one layout with probability 1/27
    (3.7%, above 2.5%), so both 95% percentile intervals are [min, max] = [+0.000, +0.060] around
    the mean +0.030. A learner on one layout has no CI."""

    def row(agent, layout, best, circle):
        return {
            "agent": agent,
            "layout": layout,
            "circle": circle,
            "curve": [{"mean": best - 0.1}, {"mean": best}],
        }

    rows = [row("a", 1001, 0.70, 0.70), row("a", 1002, 0.63, 0.60), row("a", 1003, 0.56, 0.50)]
    lines = tts.best_lines([*rows, row("b", 1001, 0.5, 0.6)])
    assert "| `a` | 3 | +0.030 | [+0.000, +0.060] | [+0.000, +0.060] |" in lines
    assert "| `b` | 1 | -0.100 | n/a | n/a |" in lines


def _bad_out_kinds(tmp: Path) -> dict[str, Path]:
    """Output paths that can never take the JSON file, each made here."""
    (tmp / "adir").mkdir()
    (tmp / "afile").write_text("x")
    ro = tmp / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return {"a directory": tmp / "adir", "below a file": tmp / "afile" / "x.json", "read-only": ro / "x.json"}


NUMERIC = ["0", "-1", "nan", "inf", "1e3", "", "ten", str(10**30)]
"""Values refused by every count flag (--episodes, --eval-every; --seed takes 0)."""


@pytest.mark.parametrize("flag", ["--episodes", "--eval-every", "--seed"])
@pytest.mark.parametrize("value", NUMERIC)
def test_every_numeric_flag_refuses_bad_values_in_one_line(tmp_path, capsys, flag, value):
    if flag == "--seed" and value == "0":
        return  # a valid seed
    with pytest.raises(SystemExit) as exc:
        tts.main(["--layouts", "1002", flag, value, "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and flag in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["--layouts", "0"], "--layouts"),
        (["--layouts", "abc"], "--layouts"),
        (["--layouts", "1002,"], "--layouts"),
        (["--layouts", "1002,1002"], "--layouts"),
        (["--layouts", "1002", "--episodes", "4", "--eval-every", "5"], "--eval-every"),
        (["--layouts", "1002", "--task", "no-such-task"], "task"),
        (["--layouts", "1002", "--agents", "no_such_agent"], "no_such_agent"),
    ],
)
def test_bad_input_names_the_flag(tmp_path, capsys, argv, field):
    assert tts.main([*argv, "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert field in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("flag", ["--out", "--md"])
@pytest.mark.parametrize("kind", ["a directory", "below a file", "read-only"])
def test_an_output_that_cannot_be_written_is_refused_before_training(
    tmp_path, capsys, monkeypatch, flag, kind
):
    """Hours of training are never spent before finding the page cannot be written."""
    bad = _bad_out_kinds(tmp_path)[kind]
    monkeypatch.setattr(tts, "warm_up", lambda *a: pytest.fail("trained before checking the outputs"))
    good = str(tmp_path / "ok.json")
    argv = ["--layouts", "1002", "--out", str(bad) if flag == "--out" else good]
    if flag == "--md":
        argv += ["--md", str(bad)]
    assert tts.main(argv) == 2
    err = capsys.readouterr().err
    assert flag in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "ok.json").exists()


def test_the_page_and_the_json_may_not_be_one_file(tmp_path, capsys):
    out = str(tmp_path / "x.json")
    assert tts.main(["--layouts", "1002", "--out", out, "--md", out]) == 2
    assert "--md" in capsys.readouterr().err
