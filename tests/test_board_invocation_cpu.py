"""Each leaderboard invocation that ran runs records its CPU time beside its wall-clock, so the
price of a row is stated in CPU seconds too (a shared machine's wall-clock says more about the
load than about the work)."""

from __future__ import annotations

import resource

from uavrl.experiments import leaderboard
from uavrl.experiments.board import sweep


def _process_cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def test_an_invocation_records_the_cpu_seconds_it_used(tmp_path) -> None:
    before = _process_cpu()
    leaderboard.run_leaderboard(
        ["paper-1level"], ["mec_hover", "random_walk"], tmp_path / "run", layouts=1, sensitivity=False
    )
    used = _process_cpu() - before  # this process and its waited-for children, measured here
    (entry,) = sweep.read_invocations(tmp_path / "run")
    assert entry["runs_run"] == 2 and entry["cpu_counts"] == "local"
    assert 0 < entry["cpu_s"] <= round(used, 1) + 0.1  # its share of what the whole call used
    # a resumed call that runs nothing records no invocation
    leaderboard.run_leaderboard(
        ["paper-1level"], ["mec_hover", "random_walk"], tmp_path / "run", layouts=1, sensitivity=False,
        resume=True,
    )  # fmt: skip
    assert len(sweep.read_invocations(tmp_path / "run")) == 1
