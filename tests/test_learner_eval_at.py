"""``learner_results --eval-at``: evaluations at given training-episode counts (a log-scale
curve) instead of every ``--eval-every`` episodes; bad lists refused in one line before any
training; a study without it stores the settings it stored before."""

from __future__ import annotations

import pytest
from uavrl.experiments import learner_results as lr

from tests.test_learner_untrained import Learner
from uavrl.core.errors import ConfigError


@pytest.fixture
def scored(monkeypatch):
    monkeypatch.setattr(lr, "score", lambda agent, task, sims: {k: agent.episode for k in sims})


def test_the_agent_learns_to_each_point_and_then_to_the_budget(scored):
    agent = Learner()
    got = list(lr.evaluations(agent, None, {3: None}, 100, (5, 16, 50)))
    assert agent.learned == [5, 16, 50, 100]
    assert got == [{3: 5}, {3: 16}, {3: 50}, {3: 100}]


def test_a_list_ending_at_the_budget_is_not_evaluated_twice(scored):
    agent = Learner()
    got = list(lr.evaluations(agent, None, {3: None}, 50, (5, 50), untrained=True))
    assert agent.learned == [5, 50]
    assert got == [{3: 0}, {3: 5}, {3: 50}]


@pytest.mark.parametrize("text", ["5,5", "10,5", "0,5", "5,101", "a,5", "5,,6", ""])
def test_bad_lists_are_refused_naming_the_field(text):
    with pytest.raises(ConfigError) as err:
        lr.parse_eval_at(text, 100)
    assert "--eval-at" in str(err.value) and "[1, 100]" in str(err.value)


def test_the_points_reach_each_seed_and_only_then_its_stored_settings(tmp_path, seed_runs):
    argv = ["--task", "paper-voice-v1", "--layouts", "2", "--episodes", "4"]
    assert lr.main([*argv, "--eval-at", "1,3", "--out", str(tmp_path / "a.json")]) == 0
    assert lr.main([*argv, "--eval-every", "2", "--out", str(tmp_path / "b.json")]) == 0
    assert lr.main([*argv, "--out", str(tmp_path / "c.json")]) == 0
    specs = seed_runs.specs
    assert [every for every, _ in seed_runs.calls] == [(1, 3), 2, 320]
    assert specs[0]["eval_at"] == [1, 3] and specs[0]["eval_every"] is None
    assert "eval_at" not in specs[1] and specs[1]["eval_every"] == 2
    assert specs[2]["eval_every"] == 320


def test_both_flags_are_refused_before_anything_is_written(tmp_path, capsys):
    argv = ["--task", "paper-voice-v1", "--episodes", "4", "--eval-at", "1,3", "--eval-every", "2"]
    with pytest.raises(ConfigError) as err:
        lr.main([*argv, "--out", str(tmp_path / "a.json")])
    assert "--eval-at" in str(err.value)
    assert list(tmp_path.iterdir()) == []
