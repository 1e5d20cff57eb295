"""Time-to-score: training stops at the first greedy evaluation at the circle centres' score, and
the page says 'not within' the budget where none reached it."""

from __future__ import annotations

import pytest
from uavrl.experiments import time_to_score as tts

from uavrl.core.errors import ConfigError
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
    assert "| 6 |" in lines[-2] and "not within 4 episodes (best 0.200)" in lines[-1]


@pytest.mark.parametrize(
    ("argv", "field"),
    [(["--layouts", "0"], "--layouts"), (["--layouts", "1002", "--eval-every", "0"], "--eval-every")],
)
def test_bad_input_names_the_flag(tmp_path, argv, field):
    with pytest.raises(ConfigError, match=field):
        tts.main([*argv, "--out", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()
