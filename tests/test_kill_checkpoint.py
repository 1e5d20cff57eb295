"""A pipelined batched PPO checkpoint written over an older one, SIGKILLed at each moment of its
write: half-way through ``state.pt``, with both files written but the folder not yet renamed into
place, and just after the rename. What is left under the checkpoint's name is always a whole pair,
the old one or the new one (every tensor and counter equal to it), never a torn file, a mix, or
nothing; a fresh agent restores it, at that pair's episode and update counts.

One fresh interpreter (one torch thread, one numba thread) trains the learner and writes the old
pair; for each moment it forks a writer that kills itself there (the fork only serialises
tensors: no thread pool is forked), so each moment is exact, not a race.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from uavrl.agents import registry

from tests.test_ppo_batch import FAST, small_sim

pytestmark = [pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL"), pytest.mark.slow]

PARAMS = {**FAST, "pipeline": True}
STEPS = 7
"""The episode length (steps) of the small world."""

WRITER = """
import io, json, os, shutil, signal, sys
from pathlib import Path

import torch

torch.set_num_threads(1)
from uavrl.agents import registry
from uavrl.core import io as files
from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator

root, stages, params = Path(sys.argv[1]), sys.argv[2].split(","), json.loads(sys.argv[3])
cfg = preset("paper").with_overrides({"uav.battery_steps": STEPS, "users.n_users": 160})
agent = registry.make_direct("mappo_batch", Simulator(cfg, 0, record_trajectory=False), params, 2)
agent.learn(3)
agent.checkpoint(root / "old")
for stage in stages:
    shutil.copytree(root / "old", root / stage / "agent")  # the old pair, where the new one goes
agent.learn(5)
agent.checkpoint(root / "new")  # the pair each killed write writes


def die():
    os.kill(os.getpid(), signal.SIGKILL)


def hooked(real, stage):  # the first change of a folder's name: killed just before it or after it
    def call(*args, **kwargs):
        if stage == "before-rename":
            die()
        out = real(*args, **kwargs)
        if out is not False:  # False: an exchange the file system could not do, nothing renamed
            die()
        return out

    return call


def torn(obj, f, *args, **kwargs):  # half of state.pt on disk, synced, then killed
    buf = io.BytesIO()
    torch.serialization.save(obj, buf)
    with open(f, "wb") as fh:
        fh.write(buf.getvalue()[: len(buf.getvalue()) // 2])
        fh.flush()
        os.fsync(fh.fileno())
    die()


died = {}
for stage in stages:
    pid = os.fork()
    if pid == 0:
        try:
            if stage == "in-state":
                torch.save = torn
            else:
                os.replace = hooked(os.replace, stage)
                if hasattr(files, "exchange_dirs"):
                    files.exchange_dirs = hooked(files.exchange_dirs, stage)
            agent.checkpoint(root / stage / "agent")
        finally:
            os._exit(0)  # the write was never killed
    died[stage] = os.waitpid(pid, 0)[1] == signal.SIGKILL
print(json.dumps(died), flush=True)
""".replace("STEPS", str(STEPS))

KEPT = {"in-state": "old", "before-rename": "old", "after-rename": "new"}
"""Each moment of the kill, and the pair that must be left under the checkpoint's name."""


def _same(a, b) -> bool:
    """Whether two loaded checkpoint states hold the same tensors and values."""
    import torch

    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def test_a_pipelined_checkpoint_killed_mid_write_leaves_a_whole_pair_that_resumes(tmp_path):
    import torch

    proc = subprocess.run(
        [sys.executable, "-c", WRITER, str(tmp_path), ",".join(KEPT), json.dumps(PARAMS)],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},  # no pool to fork
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout) == dict.fromkeys(KEPT, True)  # every writer died at its moment
    counters = {k: json.loads((tmp_path / k / "counters.json").read_text()) for k in ("old", "new")}
    assert counters["old"]["episode"] < counters["new"]["episode"]  # two different pairs
    states = {k: torch.load(tmp_path / k / "state.pt", weights_only=True) for k in ("old", "new")}
    assert "pending" in states["new"] and "rollout_generator" in states["new"]  # a pipelined one
    for stage, kept in KEPT.items():
        where = tmp_path / stage / "agent"
        # under the checkpoint's name: a whole pair, the one written before the kill or after it
        assert sorted(p.name for p in where.iterdir()) == ["counters.json", "state.pt"], stage
        assert json.loads((where / "counters.json").read_text()) == counters[kept], stage
        assert _same(torch.load(where / "state.pt", weights_only=True), states[kept]), stage
        resumed = registry.make_direct("mappo_batch", small_sim(steps=STEPS), PARAMS, 2)
        resumed.restore(where)
        assert (resumed.episode, resumed.updates) == (counters[kept]["episode"], counters[kept]["updates"])
