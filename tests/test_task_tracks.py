"""The task track is enforced, not only recorded: the standard split (and the leaderboard's
``--standard``) refuses every task of the paper's track in one line naming the task, its track and
the allowed track; studies keep the same protocol through ``held_out_split``."""

from __future__ import annotations

import pytest
from refusals import refused
from uavrl.experiments import leaderboard

from uavrl.core.errors import ConfigError
from uavrl.tasks.registry import (
    BELOW_THE_RULE,
    SUPERSEDED,
    TRACKS,
    get_task,
    held_out_split,
    standard_split,
    tasks,
)


def _paper_track() -> list[str]:
    return sorted(t.id for t in tasks().values() if t.track == "paper")


def test_the_paper_track_is_what_the_registry_says() -> None:
    paper = set(_paper_track())
    # every task below the headroom rule or superseded is on the paper's track, and the solved ones
    assert set(BELOW_THE_RULE) | set(SUPERSEDED) <= paper
    assert {"paper-v1", "paper-1level-v1", "paper-1500-v1"} <= paper
    assert {t.track for t in tasks().values()} <= set(TRACKS)


@pytest.mark.parametrize("task_id", _paper_track())
def test_the_standard_split_refuses_every_paper_track_task(task_id: str) -> None:
    with pytest.raises(ConfigError) as info:
        standard_split(task_id)
    message = str(info.value)
    assert "\n" not in message
    assert task_id in message  # the task
    assert "paper" in message  # its track
    assert "allowed: standard" in message  # the allowed track
    with pytest.raises(ConfigError):  # by spec as by id
        standard_split(get_task(task_id))


def test_a_standard_track_task_still_gets_its_split_and_studies_keep_the_protocol() -> None:
    task = get_task("paper-voice-v1")
    assert task.track == "standard"
    assert standard_split(task) == held_out_split(task)
    # a study (learner_results --split standard) on a paper-track task gets the same protocol
    paper = get_task("paper-1500-v1")
    split = held_out_split(paper)
    assert len(split.eval_layouts) >= 10 and not set(split.train_pool) & set(split.eval_layouts)


def test_the_leaderboard_standard_refuses_a_named_paper_track_task(tmp_path, capsys) -> None:
    (tmp_path / "kept.txt").write_text("x")
    argv = ["leaderboard", "--standard", "--read-only", "--tasks", "paper-v1", "--out", str(tmp_path / "lb")]
    err = refused(capsys, argv, "paper-v1", "paper", "allowed: standard", root=tmp_path)
    assert len(err.strip().splitlines()) == 1


def test_the_leaderboard_standard_defaults_to_the_standard_track() -> None:
    """Without --tasks (or with ``all``), --standard covers the standard-track tasks only: the
    default list holds paper-track tasks, which stay on the per-layout protocol."""
    for named in (None, ["all"]):
        chosen = leaderboard.chosen_tasks(named, standard=True)
        assert chosen and all(t.track == "standard" for t in chosen), named
        every = leaderboard.chosen_tasks(named, standard=False)
        assert any(t.track == "paper" for t in every)  # the paper's track keeps every task
        assert {t.id for t in chosen} == {t.id for t in every if t.track == "standard"}
    named = leaderboard.chosen_tasks(["paper-v1", "paper-voice-v1"], standard=True)
    assert [t.id for t in named] == ["paper-v1", "paper-voice-v1"]  # named: kept, then refused
