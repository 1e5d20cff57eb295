"""The stored UAV counts behind the standard splits (``uavrl/tasks/uav_counts.json``) are the
planned deployments' counts, and the splits built from them are the splits planned from scratch."""

from __future__ import annotations

import pytest

from uavrl.tasks import registry
from uavrl.tasks.registry import (
    get_task,
    held_out_split,
    split_with_counts,
    standard_split,
    stored_uav_counts,
)
from uavrl.tasks.uav_counts import planned_counts


def test_every_registered_task_has_its_counts_stored_under_its_current_hash() -> None:
    stored = stored_uav_counts()
    missing = [t.id for t in registry.tasks().values() if t.spec_hash() not in stored]
    assert missing == [], "run python -m uavrl.tasks.uav_counts (a task changed or is new)"


@pytest.mark.slow
@pytest.mark.parametrize("task_id", sorted(registry.tasks()))
def test_the_stored_counts_and_the_split_equal_those_planned_from_scratch(task_id: str) -> None:
    task = get_task(task_id)
    planned = planned_counts(task)  # every visited layout's deployment planned again
    assert stored_uav_counts()[task.spec_hash()] == planned
    for fixed in (True, False):
        from_scratch = split_with_counts(task, lambda k: planned[k], fixed)
        assert held_out_split(task, fixed) == from_scratch
    if task.track == "standard":
        assert standard_split(task) == split_with_counts(task, lambda k: planned[k])


def test_a_split_from_the_stored_counts_plans_no_deployment(monkeypatch) -> None:
    def refuse(*_args, **_kw):
        raise AssertionError("a deployment was planned")

    monkeypatch.setattr(registry, "_SPLITS", {})
    monkeypatch.setattr(registry, "_COUNTS", {})
    monkeypatch.setattr(registry, "planned_uav_count", refuse)
    split = standard_split("paper-voice-v1")
    assert split.eval_layouts[:3] == (1000, 1005, 1009) and len(split.eval_layouts) == 12
    assert standard_split("paper-voice-v1") is split  # kept per process by the task's hash


def test_a_task_without_stored_counts_plans_its_deployments(monkeypatch) -> None:
    task = get_task("paper-voice-v1")
    stored = stored_uav_counts()[task.spec_hash()]
    want = split_with_counts(task, lambda k: stored[k])
    planned: list[int] = []
    real = registry.planned_uav_count

    def spy(spec, layout):
        planned.append(layout)
        return real(spec, layout)

    monkeypatch.setattr(registry, "_SPLITS", {})
    monkeypatch.setattr(registry, "_COUNTS", {})
    monkeypatch.setattr(registry, "_STORED", {})  # as if the file were absent
    monkeypatch.setattr(registry, "planned_uav_count", spy)
    assert standard_split(task) == want
    assert set(want.eval_layouts) <= set(planned) and len(planned) == len(set(planned))
