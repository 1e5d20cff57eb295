"""A step timed under this checkout and under an earlier revision's code, round by round, in one run.

``git archive REV`` unpacks the earlier code into a temporary folder; two worker processes, one
per tree (the earlier one first on ``PYTHONPATH``), each build the same job once (numba compiles
outside the timing) and then time one round when told. The parent alternates them, so both see
the same load, and keeps every pair. Where git, the repository or the revision is missing (an
installed package, a shallow clone), the pairing is skipped and the reason is returned instead.

A job is Python source defining ``setup(**args)``, which returns ``round(name) -> [wall, cpu]``:
the round's rate per second of wall clock and per second of this process's CPU time (higher is
better; the CPU-time rate is the steadier one on a shared machine, where the wall clock also
counts the time other jobs held the cores). It must run under both trees (import paths that moved
are tried in turn).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from typing import Any

_WORKER = """
import json, sys
job, args = sys.argv[1], json.loads(sys.argv[2])
space = {}
exec(job, space)
run = space["setup"](**args)
import uavrl
print("ready", uavrl.__file__, flush=True)
for line in sys.stdin:
    name = line.strip()
    if name == "end":
        break
    print(json.dumps(run(name)), flush=True)
"""

SINGLE_STEP_JOB = """
def setup(steps, seed):
    import time
    import numpy as np
    try:
        from uavrl.core.config import preset
        from uavrl.engine.simulator import Simulator
    except ImportError:  # the flat layout before the package folders
        from uavrl.config import preset
        from uavrl.simulator import Simulator
    sim = Simulator(preset("paper"), 0, record_trajectory=False)
    actions = np.random.default_rng(seed).integers(0, 7, (steps, sim.n_uavs))

    def play(moves):
        sim.reset(seed=0)
        t0, c0 = time.perf_counter(), time.process_time()
        for a in moves:
            sim.step(a)
            if sim.done:
                sim.reset()
        return [len(moves) / (time.perf_counter() - t0), len(moves) / (time.process_time() - c0)]

    play(actions[:1000])  # compile and warm up
    return lambda name: play(actions)
"""
"""``Simulator.step`` of the paper preset on the fast backend, random actions (joint steps/s)."""

WORLDS_JOB = """
def setup(tasks, n_envs, steps, threads, budget_s):
    import time
    import numba
    import numpy as np
    from uavrl.engine.batched import BatchedSimulator
    from uavrl.tasks.registry import make_simulator
    numba.set_num_threads(threads)
    batches, rngs = {}, {}
    for task in tasks:
        batch = BatchedSimulator.for_training(make_simulator(task), n_envs, layout_per_episode=True)
        batch.reset(seed=0)
        rngs[task] = np.random.default_rng(1)
        for a in rngs[task].integers(0, 7, (5, n_envs, batch.n_uavs)):  # compile
            batch.step(a)
        batches[task] = batch

    def run(task):
        batch = batches[task]
        actions = rngs[task].integers(0, 7, (steps, n_envs, batch.n_uavs))
        t0, c0 = time.perf_counter(), time.process_time()
        done = 0
        for a in actions:
            batch.step(a)
            done += 1
            if time.perf_counter() - t0 > budget_s:
                break
        uav_steps = done * int(batch.n_uavs_each.sum())
        return [uav_steps / (time.perf_counter() - t0), uav_steps / (time.process_time() - c0)]

    return run
"""
"""``BatchedSimulator.step`` of each task's training batch (UAV-steps/s), as ``uavrl bench --worlds``."""


def repo_root() -> Path | None:
    """The git work tree this package runs from, or None (an installed copy)."""
    here = Path(__file__).resolve().parent
    try:
        command = ["git", "-C", str(here), "rev-parse", "--show-toplevel"]
        out = subprocess.run(command, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return Path(out.stdout.strip())


def earlier_tree(rev: str, into: Path) -> str | None:
    """Unpack revision ``rev`` of this repository into ``into``; the reason it could not, or None."""
    root = repo_root()
    if root is None:
        return "no git repository around this copy of the code"
    try:
        command = ["git", "-C", str(root), "archive", rev, "uavrl"]
        tar = subprocess.run(command, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return f"revision {rev} is not in this repository (a shallow clone?)"
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as archive:
        archive.extractall(into, filter="data")
    return None


class Worker:
    """One process that built ``job`` under one tree (``tree``: a folder put first on the path, or
    None for this checkout) and times a round when asked."""

    def __init__(self, job: str, args: dict[str, Any], tree: Path | None) -> None:
        env = dict(os.environ)
        if tree is not None:
            env["PYTHONPATH"] = os.pathsep.join([str(tree), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _WORKER, job, json.dumps(args)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tree,  # (python -c puts the working directory first on the path)
        )
        ready = self._expect("ready")
        if tree is not None and not ready.split(maxsplit=1)[-1].startswith(str(tree)):
            self.close()
            raise RuntimeError(f"the earlier code was not the one imported ({ready})")

    def _expect(self, what: str) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the timing worker ended before '{what}' (exit {self.proc.wait()})")
        return line.strip()

    def round(self, name: str = "") -> tuple[float, float]:
        """One timed round of ``name``: the job's (wall-clock, CPU-time) rates."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(name + "\n")
        self.proc.stdin.flush()
        wall, cpu = json.loads(self._expect("a rate"))
        return float(wall), float(cpu)

    def close(self) -> None:
        if self.proc.poll() is None and self.proc.stdin is not None:
            self.proc.stdin.write("end\n")
            self.proc.stdin.close()
        self.proc.wait()


def paired_rates(job: str, args: dict[str, Any], rev: str, names: list[str], rounds: int) -> dict[str, Any]:
    """Every name's rates under this checkout and under revision ``rev``, alternated round by
    round: ``pairs[name]`` the rounds' ((wall now, cpu now), (wall before, cpu before)),
    ``best[name]`` the best wall-clock rates (now, before), ``cpu[name]`` the best CPU-time
    rates (now, before). ``skipped``: why not."""
    with tempfile.TemporaryDirectory(prefix="uavrl-before-") as tmp:
        reason = earlier_tree(rev, Path(tmp))
        if reason is not None:
            return {"rev": rev, "skipped": reason}
        before = Worker(job, args, Path(tmp))
        now = Worker(job, args, None)
        try:
            pairs: dict[str, list[tuple[tuple[float, float], tuple[float, float]]]] = {n: [] for n in names}
            for _ in range(rounds):
                for n in names:
                    pairs[n].append((now.round(n), before.round(n)))
        finally:
            now.close()
            before.close()
    best = {n: (max(p[0][0] for p in v), max(p[1][0] for p in v)) for n, v in pairs.items()}
    cpu = {n: (max(p[0][1] for p in v), max(p[1][1] for p in v)) for n, v in pairs.items()}
    return {"rev": rev, "skipped": None, "pairs": pairs, "best": best, "cpu": cpu}


def round_ratios(res: dict[str, Any], name: str) -> str:
    """Each round's wall-clock ratio (this checkout / the revision), comma-separated."""
    return ", ".join(f"{now[0] / before[0]:.2f}" for now, before in res["pairs"][name])
