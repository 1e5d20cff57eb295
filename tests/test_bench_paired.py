"""The bench's pairing with an earlier revision: two worker processes, one per tree, alternated."""

from __future__ import annotations

from uavrl.experiments import bench_paired
from uavrl.experiments.bench import OPTIONS_LABEL, single_lines
from uavrl.experiments.bench_worlds import before_lines

JOB = """
def setup(value):
    import uavrl
    before = "uavrl-before-" in uavrl.__file__
    return lambda name: [value + len(name) + (0.5 if before else 0.0), 2.0 * value + (1.0 if before else 0.0)]
"""
"""Tells the trees apart: the earlier one is unpacked into a folder named uavrl-before-*."""


def test_each_round_is_timed_under_both_trees_in_turn():
    res = bench_paired.paired_rates(JOB, {"value": 1.0}, "HEAD", ["", "ab"], rounds=2)
    assert res["skipped"] is None
    both = ((1.0, 2.0), (1.5, 3.0))
    assert res["pairs"] == {"": [both, both], "ab": [((3.0, 2.0), (3.5, 3.0))] * 2}
    assert res["best"] == {"": (1.0, 1.5), "ab": (3.0, 3.5)}
    assert res["cpu"] == {"": (2.0, 3.0), "ab": (2.0, 3.0)}


def test_a_revision_git_does_not_have_is_skipped_with_the_reason():
    res = bench_paired.paired_rates(JOB, {"value": 1.0}, "no-such-revision", [""], rounds=1)
    assert res["skipped"] is not None and "no-such-revision" in res["skipped"]
    assert "Not timed" in single_lines(res)[-2]
    assert "Not timed" in before_lines(res, 64)[-2]


def test_the_lines_state_both_rates_and_each_rounds_ratio():
    res = {
        "rev": "abc1234",
        "skipped": None,
        "best": {"step": (12.0, 10.0)},
        "cpu": {"step": (20.0, 16.0)},
        "pairs": {"step": [((12.0, 20.0), (10.0, 16.0)), ((11.0, 19.0), (10.0, 16.0))]},
    }
    text = " ".join(single_lines(res))
    assert "12 joint steps/s" in text and "abc1234: 10" in text and "1.20x" in text and "1.20, 1.10" in text
    assert "20 against 16 (1.25x)" in text
    assert "(before the batch-first engine)" in text
    head = single_lines(res, OPTIONS_LABEL)[0]
    assert "abc1234 (before the channel options: what they cost while off)" in head
    res["best"], res["cpu"] = {"disaster-v1": (300.0, 200.0)}, {"disaster-v1": (500.0, 400.0)}
    res["pairs"] = {"disaster-v1": [((300.0, 500.0), (200.0, 400.0))]}
    assert "| disaster-v1 | 300 | 200 | 1.50x | 1.50 | 500, 400, 1.25x |" in before_lines(res, 64)
