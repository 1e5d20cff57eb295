"""Published tasks keep their published hashes.

The hashes below are the ones the v1 tasks were published under (docs/leaderboard/scores.json
records the same values for its runs). A new config field that changes them, at the value that
reproduces the old code, belongs in ``registry.HASH_NEUTRAL``; a field that changes what a task
is must come with a new task version instead.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from uavrl.tasks.registry import HASH_NEUTRAL, get_task

PUBLISHED = {
    "paper-v1": "0a616cf4c794e1fb",
    "paper-1level-v1": "bcee1576974ca47d",
    "paper-1500-v1": "8e77eb915255281a",
    "paper-rate-v1": "3d478eda7a33de20",
    "paper-voice-v1": "29e0c73eb7539f8b",
    "suburban-voice-v1": "4e3d910e1bafb17b",
    "urban-voice-v1": "c02d5ef222792c22",
    "dense-urban-voice-v1": "030779988ca2bb01",
    "highrise-urban-voice-v1": "9832b4145b73e59a",
    "generalize-v1": "6fca1b7cc64800b6",
    "mobile-v1": "5f5f9f19636e27a5",
    "aftershock-v1": "83a3819e27305fc3",
    "energy-v1": "9c03cd1b5ef4aee0",
    "disaster-v1": "c541eb95d6d474b0",
    # the v2 tasks and disaster-v3 as registered (their first measurements were made under these)
    "energy-v2": "83728108583f61b5",
    "disaster-v2": "e59af9d239bc55c1",
    "aftershock-v2": "aa3dd040e898d774",
    "disaster-v3": "eba4aa8e9be4d089",
    # generalize-v2 as registered (its headroom was measured under it)
    "generalize-v2": "d0939668f852572e",
    # mobile-v2 as registered (its headroom was measured under its config hash, the same)
    "mobile-v2": "41ffe7dbaf31bab0",
}


@pytest.mark.parametrize("task_id", sorted(PUBLISHED))
def test_a_published_task_keeps_its_hash(task_id: str) -> None:
    assert get_task(task_id).spec_hash() == PUBLISHED[task_id]


def test_the_published_hashes_are_the_ones_the_committed_scores_record() -> None:
    scores = Path(__file__).resolve().parents[1] / "docs" / "leaderboard" / "scores.json"
    if not scores.is_file():
        pytest.skip("no committed scores.json")
    text = scores.read_text()
    data = json.loads(text)
    recorded = {
        row["task"]: row["task_hash"]
        for row in _rows(data)
        if isinstance(row, dict) and "task_hash" in row and row.get("task") in PUBLISHED
    }
    assert recorded, "scores.json records no task hash"
    for task_id, digest in recorded.items():
        assert digest == PUBLISHED[task_id], task_id


def _rows(data: object):
    """Every dict nested anywhere in ``data``."""
    if isinstance(data, dict):
        yield data
        for value in data.values():
            yield from _rows(value)
    elif isinstance(data, list):
        for value in data:
            yield from _rows(value)


@pytest.mark.parametrize("field", sorted(HASH_NEUTRAL))
def test_a_neutral_field_set_to_another_value_is_another_task(field: str) -> None:
    task = get_task("paper-v1")
    section, key = field.split(".")
    neutral = HASH_NEUTRAL[field]
    other = {
        str: {"mean": "drawn", "error": "extrapolate", "constant": "earth_pico"}.get(neutral, neutral),
        float: neutral + 1.0 if isinstance(neutral, float) else neutral,
    }[type(neutral)]
    changed = task.__class__(**{**_fields(task), "overrides": {**task.overrides, field: other}})
    assert changed.config(0).to_dict()[section][key] == other
    assert changed.spec_hash() != task.spec_hash()


def _fields(task) -> dict:
    return {f.name: getattr(task, f.name) for f in dataclasses.fields(task)}
