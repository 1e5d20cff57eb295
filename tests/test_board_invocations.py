"""The page's sentence on the invocations that ran its runs counts only the page's tasks' runs."""

from __future__ import annotations

from uavrl.experiments.board.sweep import invocations_sentence, runs_by_task

ENTRIES = [
    {"tasks": ["a-v1"], "runs_run": 2, "wall_time_s": 60.0, "load_start": [1.0], "load_end": [2.0]},
    {"tasks": ["a-v1", "b-v1"], "runs_run": 3, "wall_time_s": 120.0, "load_start": [9.0], "load_end": [9.5]},
    {"tasks": ["a-v1", "b-v1", "c-v1", "d-v1"], "runs_run": 6, "wall_time_s": 240.0},
    {
        "tasks": ["a-v1", "c-v1"],
        "runs_run": 5,
        "runs_by_task": {"a-v1": 1, "c-v1": 4},
        "wall_time_s": 30.0,
        "load_start": [3.0],
        "load_end": [4.0],
    },
]


def test_older_invocations_are_attributed_to_the_tasks_they_named_first() -> None:
    assert runs_by_task(ENTRIES) == [
        ({"a-v1": 2}, True),
        ({"b-v1": 3}, True),
        ({"c-v1": 3, "d-v1": 3}, True),  # shared evenly among the tasks it added
        ({"a-v1": 1, "c-v1": 4}, False),  # recorded per task: read as it is
    ]


def test_only_the_pages_tasks_runs_are_counted_and_the_others_named_apart() -> None:
    text = invocations_sentence(ENTRIES, ["a-v1", "c-v1"])
    # kept: the 1st (a: 2 runs), the 3rd (c: 3; d is not on the page) and the 4th (a 1 + c 4)
    assert text.startswith(
        "The 3 invocation(s) that ran these runs (`invocations.json` in the run directory) took "
        "5.5 min end to end for 10 runs of this page's tasks, 1-minute load average 1.0 to 4.0"
    ), text
    assert "(1 of them also ran runs of tasks not on this page, in that wall-clock)" in text
    assert "Older invocations record no runs per task" in text
    assert text.endswith(
        "1 other invocation(s) recorded there ran 3 runs of tasks not on this page (2.0 min), "
        "not counted here."
    )
    # without the page's tasks: every invocation, as before
    assert "The 4 invocation(s)" in invocations_sentence(ENTRIES) and "16 runs" in invocations_sentence(
        ENTRIES
    )
    only_new = invocations_sentence(ENTRIES[3:], ["a-v1", "c-v1"])
    assert "Older" not in only_new and "other invocation" not in only_new and "5 runs" in only_new
    assert invocations_sentence([], ["a-v1"]) == "" and invocations_sentence(ENTRIES, ["z-v1"]) == ""
