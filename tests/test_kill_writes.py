"""Files the project rewrites survive a writer killed at the worst moment.

Each writer runs in a forked child whose file writes (``Path.write_text``/``write_bytes``, the
calls the project's atomic writer makes) are cut in half: the first half is written and synced,
the child says so through a pipe and waits, and the test SIGKILLs it there. The old file must
still be there, byte for byte (a writer that wrote the file in place would leave the half). The
same writers interrupted by an exception mid-write must leave the old file and no temporary file.
(A fork, not a fresh interpreter: the writers below do no numeric work, so no thread pool is
forked, and the child needs no second import of the package.)
"""

from __future__ import annotations

import json
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments.board import incumbents

from uavrl.core.io import append_line
from uavrl.tasks import uav_counts

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no fork on Windows")

NEW_ENTRY = {"task": "paper-v1", "counts": {"0": 9}}


def _tear_writes(monkeypatch: pytest.MonkeyPatch, then: Callable[[], None]) -> None:
    """Make ``Path.write_text``/``write_bytes`` write half their data (synced), then call ``then``."""

    def torn(self: Path, data: str | bytes, *args: object, **kwargs: object) -> None:
        raw = data.encode() if isinstance(data, str) else data
        with open(self, "wb") as fh:
            fh.write(raw[: len(raw) // 2])
            fh.flush()
            os.fsync(fh.fileno())
        then()

    monkeypatch.setattr(Path, "write_text", torn)
    monkeypatch.setattr(Path, "write_bytes", torn)


def _killed_mid_write(
    monkeypatch: pytest.MonkeyPatch,
    writer: Callable[[], object],
    cut: Callable[[pytest.MonkeyPatch, Callable[[], None]], None] | None = None,
) -> None:
    """Run ``writer`` in a forked child, SIGKILL it once half of a write is on disk (or wherever
    ``cut(monkeypatch, then)`` makes it call ``then``)."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            os.close(read_end)

            def report_and_wait() -> None:
                os.write(write_end, b"torn\n")
                signal.pause()

            (cut or _tear_writes)(monkeypatch, report_and_wait)
            writer()
            os.write(write_end, b"finished\n")
        finally:
            os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        line = pipe.readline().strip()  # blocks until the half is on disk (or the writer ends)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    assert line == b"torn", f"the writer never reached a write: {line!r}"


def _interrupted_mid_write(monkeypatch: pytest.MonkeyPatch, writer: Callable[[], object]) -> None:
    def interrupt() -> None:
        raise KeyboardInterrupt("interrupted mid-write")

    with monkeypatch.context() as m:
        _tear_writes(m, interrupt)
        with pytest.raises(KeyboardInterrupt):
            writer()


def _old_counts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Callable[[], object], Path, bytes]:
    path = tmp_path / "uav_counts.json"
    old = b'{"tasks": {\n "old": {"task":"paper-v1","counts":{"0":8,"1":9}}\n}}\n'
    path.write_bytes(old)
    monkeypatch.setattr(uav_counts, "counts_document", lambda specs: {"new": NEW_ENTRY})
    return lambda: uav_counts.write(path), path, old


def _old_floors(tmp_path: Path) -> tuple[Callable[[], object], Path, bytes]:
    docs = tmp_path / "docs"
    path = docs / "leaderboard" / "reference_floors.json"
    path.parent.mkdir(parents=True)
    old = (json.dumps({f"static/{k}": 0.5 + k / 100 for k in range(40)}, indent=1) + "\n").encode()
    path.write_bytes(old)
    return lambda: incumbents.update_floors(docs, {"static/new": 0.75}), path, old


def _no_temporaries(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_uav_counts_killed_mid_write_keeps_the_old_file(tmp_path: Path, monkeypatch) -> None:
    writer, path, old = _old_counts(tmp_path, monkeypatch)
    _killed_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old


def test_uav_counts_interrupted_mid_write_keeps_the_old_file(tmp_path: Path, monkeypatch) -> None:
    writer, path, old = _old_counts(tmp_path, monkeypatch)
    _interrupted_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old
    _no_temporaries(tmp_path)
    writer()  # left alone, the same writer replaces the file (so the cuts above cut a real write)
    assert json.loads(path.read_text()) == {"tasks": {"new": NEW_ENTRY}}


def test_reference_floors_killed_mid_write_keep_every_old_floor(tmp_path: Path, monkeypatch) -> None:
    writer, path, old = _old_floors(tmp_path)
    _killed_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old


def test_reference_floors_interrupted_mid_write_keep_every_old_floor(tmp_path: Path, monkeypatch) -> None:
    writer, path, old = _old_floors(tmp_path)
    _interrupted_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old
    _no_temporaries(path.parent)
    writer()
    assert json.loads(path.read_text())["static/new"] == 0.75


def test_city_los_figure_interrupted_mid_write_keeps_the_old_figure(tmp_path: Path, monkeypatch) -> None:
    """``uavrl city-los --figure``: a save that fails half-way leaves the old PNG."""
    from matplotlib.figure import Figure
    from uavrl.experiments.commands import city_los

    path = tmp_path / "city-los.png"
    old = b"\x89PNG an old figure" * 50
    path.write_bytes(old)

    def torn_savefig(self: Figure, fname: str | Path, **kwargs: object) -> None:
        Path(fname).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt("interrupted mid-write")

    monkeypatch.setattr(Figure, "savefig", torn_savefig)
    from uavrl.radio import city

    edges = np.linspace(5.0, 85.0, 9)  # any curves: the figure is what is written, not what it shows
    curves = {name: (edges, edges / 90, 100, 5.0, 0.3, edges / 90) for name in city.ENVIRONMENTS}
    with pytest.raises(KeyboardInterrupt):
        city_los._figure(curves, path)
    assert path.read_bytes() == old
    _no_temporaries(tmp_path)


def _old_log(tmp_path: Path) -> tuple[Callable[[], object], Path, bytes]:
    path = tmp_path / "command.txt"
    old = b"uavrl tune --agent ppo --trials 4\n" * 20
    path.write_bytes(old)
    return lambda: append_line(path, "uavrl tune --agent ppo --trials 8"), path, old


def test_a_line_appended_to_a_command_log_killed_mid_write_keeps_the_old_lines(tmp_path, monkeypatch) -> None:
    """``tune``'s command.txt: appended by an atomic rewrite, so a kill leaves no half line."""
    writer, path, old = _old_log(tmp_path)
    _killed_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old


def test_a_line_appended_to_a_command_log_interrupted_mid_write_keeps_the_old_lines(
    tmp_path, monkeypatch
) -> None:
    writer, path, old = _old_log(tmp_path)
    _interrupted_mid_write(monkeypatch, writer)
    assert path.read_bytes() == old
    _no_temporaries(tmp_path)
    writer()
    assert path.read_bytes() == old + b"uavrl tune --agent ppo --trials 8\n"


def _old_checkpoint(tmp_path: Path) -> tuple[Callable[[], object], Path]:
    """A batched learner's checkpoint folder holding an old pair, and a writer of a new pair."""
    import torch
    from uavrl.agents.torch_files import write_checkpoint

    path = tmp_path / "agent"
    write_checkpoint(path, {"w": torch.zeros(3)}, {"updates": 1, "meta": {"k": 1}})
    return lambda: write_checkpoint(path, {"w": torch.ones(3)}, {"updates": 2, "meta": {"k": 1}}), path


def _read_pair(path: Path) -> tuple[float, int]:
    from uavrl.agents.torch_files import read_checkpoint

    state, counters = read_checkpoint(path, {"k": 1}, "a test checkpoint")
    return float(state["w"].sum()), int(counters["updates"])


def test_a_checkpoint_killed_between_its_two_files_keeps_the_old_pair(tmp_path: Path, monkeypatch):
    """``state.pt`` and ``counters.json`` (the batched learners' and the pipelined rollout's
    checkpoint) are one unit: a kill while the second is written leaves the old pair whole, never
    the new tensors beside the old counters."""
    writer, path = _old_checkpoint(tmp_path)
    _killed_mid_write(monkeypatch, writer)  # torch.save is whole; counters.json is torn, then killed
    assert _read_pair(path) == (0.0, 1)


def test_a_checkpoint_interrupted_between_its_two_files_keeps_the_old_pair(tmp_path: Path, monkeypatch):
    writer, path = _old_checkpoint(tmp_path)
    _interrupted_mid_write(monkeypatch, writer)
    assert _read_pair(path) == (0.0, 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent"]  # no temporary folder left
    writer()  # left alone, the same writer replaces the pair (so the cuts above cut a real write)
    assert _read_pair(path) == (3.0, 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent"]
    assert sorted(p.name for p in path.iterdir()) == ["counters.json", "state.pt"]


def _fresh_refs_merging(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """``fresh_refs``' loop over two fresh layouts of a task (the planner faked: no numeric work),
    merging each plan into a plan cache that already holds five entries; the writer, the cache
    and its old entries."""
    from test_plan_cache import STATIC
    from uavrl.experiments import plan_cache
    from uavrl.experiments.board import fresh_refs

    from uavrl.tasks.registry import get_task

    task = get_task("paper-v1")
    docs = tmp_path / "docs"
    path = fresh_refs.docs_cache_path(docs)
    path.parent.mkdir(parents=True)
    old = {fresh_refs.reference_key(task, k): {**STATIC, "planner": 0.5 + k / 100} for k in range(5)}
    plan_cache.save_cache(path, old)
    monkeypatch.setattr(fresh_refs, "cell_layouts", lambda out, task, skipped=None: {"cell": [4242, 4243]})
    monkeypatch.setattr(fresh_refs, "reference", lambda task, layout, cache, stored=None: dict(STATIC))
    new = {fresh_refs.reference_key(task, k) for k in (4242, 4243)}

    def writer() -> None:
        fresh_refs.plan_fresh(tmp_path / "out", docs, [task], say=lambda line: None)

    return writer, path, old, new


def _cut_at_second_rename(monkeypatch: pytest.MonkeyPatch, then: Callable[[], None]) -> None:
    """Call ``then`` just before the second ``os.replace``: the first plan's merge is in place and
    the second's temporary file is whole, not yet renamed onto the cache."""
    real, calls = os.replace, []

    def replace(*args: object, **kwargs: object) -> None:
        calls.append(args)
        if len(calls) == 2:
            then()
        real(*args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("moment", ["torn mid-write", "before the second rename"])
def test_fresh_refs_killed_in_its_plan_cache_merge_loses_no_entry(tmp_path: Path, monkeypatch, moment):
    """``fresh_refs`` merges each plan into the plan cache under its lock as it is made: a kill in
    the middle of a merge leaves the cache readable with every entry it held (and the plans merged
    before); the lock dies with the writer, and the next call merges the rest and leaves no
    temporary file."""
    from uavrl.experiments import plan_cache

    writer, path, old, new = _fresh_refs_merging(tmp_path, monkeypatch)
    cut = _cut_at_second_rename if moment == "before the second rename" else None
    _killed_mid_write(monkeypatch, writer, cut)
    data = json.loads(path.read_text())  # whole JSON, never half a file
    assert {k: data[k] for k in old} == old  # every entry it held
    assert len(set(data) - set(old)) == (1 if cut else 0)  # and the plan merged before the kill
    assert plan_cache.read_cache(path) == data  # every entry sound
    assert list(path.parent.glob(".*.tmp"))  # the dead writer's temporary file
    writer()  # the next call: not blocked by the dead writer's lock
    assert set(plan_cache.read_cache(path)) == set(old) | new
    assert not list(path.parent.glob(".*.tmp"))  # cleared under the lock
