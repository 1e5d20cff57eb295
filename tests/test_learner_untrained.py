"""``learner_results --untrained``: each seed's curve starts with the policy's scores before any
training (a row at 0 episodes), then the training rows as without it; the seed files of a study
with it are not read back by one without it."""

from __future__ import annotations

import pytest
from uavrl.experiments import learner_results as lr


class Learner:
    """An agent stub: ``learn`` moves its episode count, the scores read it."""

    def __init__(self) -> None:
        self.episode = 0
        self.learned: list[int] = []

    def learn(self, target: int) -> None:
        self.learned.append(target)
        self.episode = target


@pytest.fixture
def scored(monkeypatch):
    monkeypatch.setattr(lr, "score", lambda agent, task, sims: {k: agent.episode for k in sims})


def test_the_untrained_row_comes_first_and_the_training_is_unchanged(scored):
    plain, first = Learner(), Learner()
    without = list(lr.evaluations(plain, None, {7: None}, 5, 2))
    with_it = list(lr.evaluations(first, None, {7: None}, 5, 2, untrained=True))
    assert without == [{7: 2}, {7: 4}, {7: 5}]
    assert with_it == [{7: 0}, *without]
    assert first.learned == plain.learned == [2, 4, 5]


def test_the_flag_reaches_each_seed_and_its_stored_settings(tmp_path, seed_runs):
    argv = ["--task", "paper-voice-v1", "--layouts", "2", "--episodes", "4", "--eval-every", "2"]
    assert lr.main([*argv, "--out", str(tmp_path / "a.json"), "--untrained"]) == 0
    assert lr.main([*argv, "--out", str(tmp_path / "b.json")]) == 0
    specs = seed_runs.specs
    assert [kwargs.get("untrained") for _, kwargs in seed_runs.calls] == [True, False]
    # a seed stored by one is never resumed by the other; a study without the flag keeps the
    # settings its seed files had before the flag existed
    assert specs[0]["untrained"] is True and "untrained" not in specs[1]
    assert {k: v for k, v in specs[0].items() if k != "untrained"} == specs[1]


def test_zero_episodes_is_the_untrained_policy_alone_and_refused_without_the_flag(tmp_path, capsys):
    import subprocess
    import sys

    argv = ["--task", "paper-voice-v1", "--episodes", "0", "--out", str(tmp_path / "a.json")]
    res = subprocess.run(
        [sys.executable, "-m", "uavrl.experiments.learner_results", *argv],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 2 and "--episodes" in res.stderr and "--untrained" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "a.json").exists()


def test_an_untrained_study_of_one_layout_scores_the_policy_before_training(tmp_path):
    import json

    out = tmp_path / "u.json"
    small = ["-p", "n_envs=2", "-p", "rollout_steps=4", "-p", "hidden=8", "-p", "centre_prior=3"]
    argv = ["--task", "paper-voice-v1", "--layouts", "1", "--episodes", "0", "--untrained", *small]
    assert lr.main([*argv, "--out", str(out)]) == 0
    record = json.loads(out.read_text())
    run = record["runs"][0]
    assert [row["episodes"] for row in run["curve"]] == [0]
    assert run["curve"][0]["uav_transitions"] == 0
    # the study's scores are that untrained policy's, paired against the circle centres
    assert run["agent"] == {k: float(v) for k, v in run["curve"][0]["layouts"].items()}
