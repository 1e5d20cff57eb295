"""Learning-track evaluation behind a process boundary: the evaluation world never enters the
agent's process.

The harness starts a worker (``python -I -m uavrl.experiments.eval_worker``, a fresh interpreter:
nothing of the agent's process is inherited, unlike a fork) and talks to it over a pipe, the way
gymnasium's ``AsyncVectorEnv`` talks to its workers, with two differences that matter here:

- **no pickles**: every message is a length-prefixed JSON header followed by raw arrays of a few
  allowed dtypes (:func:`encode` / :func:`decode`), so nothing an agent writes into the pipe can
  run code in the worker;
- **the worker keeps the score**: it builds the evaluation layouts, plays the episodes in a fixed
  order (a reset only for the next episode, a step only inside an episode, every action checked),
  records every episode itself and hands back the records at the end. Its step count must equal
  the harness's, so a pipe driven from outside the harness is detected and the run refused.

The agent's side only ever holds observations, rewards and a :class:`~uavrl.agents.view.TaskView`.

**Lockstep** (an agent whose ``pure_act`` says its ``act`` is a pure function of the observation
and the view, with nothing kept between calls, e.g. the batched learners' greedy networks): the
worker plays every layout's episode ``k`` at once, one message per step for all of them instead of
one per layout and step. Each layout's simulator plays the same episodes in the same order with
the same actions as in the one-at-a-time order, so the records are identical; only the number of
round trips over the pipe changes (by the number of layouts).

**The view's unchanging part** (the grid and the areas, :data:`STILL`: about 0.2 MB of area masks
on a paper-voice layout) travels with a reset and afterwards only when it changed; the harness
keeps the last one it received, so every step's :class:`TaskView` is the same as if all of it had
been sent.

**One worker for many evaluations** (:class:`EvalWorker`, what the leaderboard's runs use): after
``finish`` the worker waits for the next ``start`` instead of exiting, so a run's evaluations at
every budget point share one interpreter (its imports and compiled step), and each evaluation
layout's simulator is built once per worker and configuration (reset with the episode's seed
before every episode, as it is between the episodes of one evaluation).

**A fresh split** (:class:`FreshSplit`): the worker draws the split's seed itself (64 random bits
from the OS) and the layouts from it, and reveals both only with the results, so no process
holding the agent can know the layouts before they are played.

What this does not stop (stated, not hidden): code in the agent's process can rewrite the
harness's own Python there (monkeypatching the recorder), can rebuild a *published* layout from
its public seed (the fresh split is what shows such an agent up: a gap between the published and
the fresh split), and, as the same OS user, can read the worker's memory (``/proc/<pid>/mem``,
ptrace). Closing those needs the worker under another OS user, container or machine; the
protocol (bytes over a pipe) allows that, the shipped harness does not do it.
"""

from __future__ import annotations

import json
import secrets
import struct
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.base import Agent, EpisodeRecord
from uavrl.agents.view import TaskView

from uavrl.core import guard
from uavrl.core.errors import UavrlError
from uavrl.core.frames import read_frame, serve_stdio, write_frame
from uavrl.core.guard import sealed

STILL = ("cell_m", "z_levels_m", "origin", "size", "mask")
"""The arrays of a :class:`TaskView` that change only with the deployment (sent when they change)."""
_DTYPES = {"<f4": np.float32, "<f8": np.float64, "<i8": np.int64, "|b1": np.bool_}
_MAX_MESSAGE = 256 * 2**20
FRESH_LOW = 100_000
"""Fresh-split layout seeds are drawn from [FRESH_LOW, 2**31): above every published split."""


class IsolationError(UavrlError):
    """The evaluation worker failed, or its record disagrees with what the harness sent."""


# ----------------------------------------------------------------------------- the wire format
def encode(meta: dict[str, Any], arrays: dict[str, NDArray[Any]] | None = None) -> bytes:
    """One message: ``meta`` (JSON) and named arrays (raw little-endian bytes)."""
    arrays = arrays or {}
    specs, blobs = [], []
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        if a.dtype == np.float32:
            a = a.astype("<f4")
        elif a.dtype.kind == "f":
            a = a.astype("<f8")
        elif a.dtype.kind in "iu":
            a = a.astype("<i8")
        elif a.dtype.kind == "b":
            a = a.astype("|b1")
        else:
            raise TypeError(f"array {name!r} of dtype {a.dtype} cannot be sent")
        specs.append([name, a.dtype.str, list(a.shape)])
        blobs.append(a.tobytes())
    header = json.dumps({"meta": meta, "arrays": specs}).encode()
    return struct.pack("<I", len(header)) + header + b"".join(blobs)


def decode(data: bytes) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """What :func:`encode` wrote; ValueError for anything else (no code runs on decoding)."""
    if len(data) < 4:
        raise ValueError("message too short")
    (n,) = struct.unpack("<I", data[:4])
    head = json.loads(data[4 : 4 + n].decode())
    if not isinstance(head, dict) or not isinstance(head.get("meta"), dict):
        raise ValueError("message header is not an object")
    arrays, at = {}, 4 + n
    for name, dtype, shape in head.get("arrays", []):
        if dtype not in _DTYPES or not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ValueError(f"array {name!r}: dtype {dtype} or shape {shape} not allowed")
        size = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        if at + size > len(data):
            raise ValueError(f"array {name!r} runs past the message")
        arrays[str(name)] = np.frombuffer(data, dtype=dtype, count=int(np.prod(shape)), offset=at).reshape(
            shape
        )
        at += size
    if at != len(data):
        raise ValueError("trailing bytes after the arrays")
    return head["meta"], arrays


def write_message(
    stream: IO[bytes], meta: dict[str, Any], arrays: dict[str, NDArray[Any]] | None = None
) -> None:
    write_frame(stream, encode(meta, arrays))


def read_message(stream: IO[bytes]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    return decode(read_frame(stream, _MAX_MESSAGE))


# ----------------------------------------------------------------------------- the split
@dataclass(frozen=True)
class FreshSplit:
    """A split drawn by the worker at run time from a seed it chooses (revealed with the results).

    Attributes:
        n_layouts: layouts to draw (>= 10 for a ranked evaluation).
        exclude: layout seeds never to draw (the task's training and published evaluation layouts).
        n_uavs: the UAV count every drawn layout must give (0: any), for policies whose spaces are
            fixed by the training layouts.
    """

    n_layouts: int
    exclude: tuple[int, ...] = field(default_factory=tuple)
    n_uavs: int = 0


def draw_fresh_layouts(config: Any, split: FreshSplit, split_seed: int) -> list[int]:
    """The layouts of ``split`` drawn from ``split_seed`` (deterministic: a recorded seed redraws them)."""
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.scenario import make_scenario

    rng = np.random.default_rng(split_seed)
    out: list[int] = []
    excluded = set(split.exclude)
    for _ in range(200 * max(split.n_layouts, 1)):
        seed = int(rng.integers(FRESH_LOW, 2**31))
        if seed in excluded or seed in out:
            continue
        if split.n_uavs and plan_deployment(make_scenario(config, seed)).n_uavs != split.n_uavs:
            continue
        out.append(seed)
        if len(out) == split.n_layouts:
            return out
    raise IsolationError(f"fresh split: fewer than {split.n_layouts} layouts with {split.n_uavs} UAVs found")


# ----------------------------------------------------------------------------- the parent's side
@dataclass
class IsolatedResult:
    """What the worker recorded: one record per (layout, episode), the layouts and the split seed."""

    layouts: list[int]
    records: list[list[EpisodeRecord]]  # [layout][episode]
    split_seed: int | None
    n_uavs: int


def evaluate_isolated(
    agent: Agent,
    config: Any,
    layouts: Sequence[int] | FreshSplit,
    episodes: int,
    episode_seeds: Sequence[int],
    worker: EvalWorker | None = None,
) -> IsolatedResult:
    """Greedy evaluation of a learning-track ``agent`` with the worlds in a worker process.

    Args:
        agent: the trained agent; it is handed observations and a TaskView, never a simulator.
        config: the resolved :class:`uavrl.config.Config` of the evaluation.
        layouts: the evaluation layout seeds, or a :class:`FreshSplit` the worker draws.
        episodes: evaluation episodes per layout.
        episode_seeds: the reset seed of each of those episodes (``len == episodes``).
        worker: a worker kept open by the caller (:class:`EvalWorker`) for several evaluations;
            None: one started and closed for this evaluation.

    An agent with ``pure_act`` is played in lockstep over the layouts (the module's docstring):
    the same records as one layout at a time, with fewer round trips.

    Raises IsolationError when the worker fails or its record disagrees with what the harness sent.
    """
    if len(episode_seeds) != episodes:
        raise ValueError("one reset seed per evaluation episode")
    start: dict[str, Any] = {
        "op": "start",
        "config": config.to_dict(),
        "episodes": int(episodes),
        "episode_seeds": [int(s) for s in episode_seeds],
        "mode": agent.observation_mode,
    }
    if isinstance(layouts, FreshSplit):
        start["fresh"] = {"n": layouts.n_layouts, "exclude": list(layouts.exclude), "n_uavs": layouts.n_uavs}
    else:
        start["layouts"] = [int(k) for k in layouts]
    lockstep = bool(getattr(agent, "pure_act", False))
    start["lockstep"] = lockstep
    own = worker is None
    worker = EvalWorker() if worker is None else worker
    try:
        meta, _ = worker.call(start)
        with sealed():  # the agent's code runs sealed (its training world is in this process)
            if lockstep:
                sent = _play_lockstep(agent, worker, int(meta["n_layouts"]), episodes)
            else:
                sent = _play_in_order(agent, worker, int(meta["n_episodes"]))
        meta, arrays = worker.call({"op": "finish", "steps_sent": sent})
    finally:
        if own:
            worker.close()
    return _result(meta, arrays, episodes)


def _play_in_order(agent: Agent, worker: EvalWorker, total: int) -> int:
    """Every episode one after the other; the steps sent."""
    sent, still = 0, _Still()
    for i in range(total):
        meta, arrays = worker.call({"op": "reset", "index": i})
        view = TaskView.from_arrays(still.fill(0, arrays))
        agent.reset_episode(view)
        while not meta["done"]:
            action = np.asarray(agent.act(arrays["obs"], view), dtype=np.int64)
            meta, arrays = worker.call({"op": "step"}, {"action": action})
            view = TaskView.from_arrays(still.fill(0, arrays))
            sent += 1
        guard.check(agent, f"agent {agent.name!r}'s evaluation episode")  # its tripwire, if bound
    return sent


def _play_lockstep(agent: Agent, worker: EvalWorker, n_layouts: int, episodes: int) -> int:
    """Episode ``k`` of every layout at once, for k in order; the steps sent."""
    sent, still = 0, _Still()
    for k in range(episodes):
        meta, arrays = worker.call({"op": "reset_round", "round": k})
        views = {}
        for j in range(n_layouts):
            views[j] = TaskView.from_arrays(still.fill(j, _world(arrays, j)))
            agent.reset_episode(views[j])
        while not all(meta["done"]):
            actions = {}
            for j in range(n_layouts):
                if not meta["done"][j]:
                    obs = arrays[f"{j}.obs"]
                    actions[f"{j}.action"] = np.asarray(agent.act(obs, views[j]), dtype=np.int64)
            meta, arrays = worker.call({"op": "step_round"}, actions)
            sent += len(actions)
            views = {
                j: TaskView.from_arrays(still.fill(j, _world(arrays, j)))
                for j in range(n_layouts)
                if not meta["done"][j]
            }
        guard.check(agent, f"agent {agent.name!r}'s evaluation round")  # its tripwire, if bound
    return sent


class _Still:
    """The harness's copy of each world's :data:`STILL` arrays: the last ones received."""

    def __init__(self) -> None:
        self.last: dict[int, dict[str, NDArray[Any]]] = {}

    def fill(self, world: int, arrays: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
        """``arrays`` with the STILL ones it lacks taken from the last received for ``world``."""
        mine = self.last.setdefault(world, {})
        for name in STILL:
            if name in arrays:
                mine[name] = arrays[name]
            elif name in mine:
                arrays[name] = mine[name]
            else:
                raise IsolationError(f"evaluation worker: the view's {name!r} was never sent")
        return arrays


def _world(arrays: dict[str, NDArray[Any]], j: int) -> dict[str, NDArray[Any]]:
    """Layout ``j``'s arrays of a lockstep message (named ``<j>.<name>``)."""
    prefix = f"{j}."
    return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}


def _result(meta: dict[str, Any], arrays: dict[str, NDArray[Any]], episodes: int) -> IsolatedResult:
    layouts = [int(k) for k in meta["layouts"]]
    rows = meta["records"]
    recs = [
        EpisodeRecord(
            episode=int(r["episode"]),
            env_steps=int(r["steps"]),
            steps=int(r["steps"]),
            system_reward=float(r["system_reward"]),
            uav_rewards=np.array(r["uav_rewards"], dtype=np.float64),
            success=bool(r["success"]),
            coverage_final=float(r["coverage_final"]),
            coverage_best=float(r["coverage_best"]),
            tbs_rate_loss=float(r["tbs_rate_loss"]),
            wall_time_s=float(r["wall_time_s"]),
        )
        for r in rows
    ]
    grouped = [recs[j * episodes : (j + 1) * episodes] for j in range(len(layouts))]
    return IsolatedResult(layouts, grouped, meta.get("split_seed"), int(meta["n_uavs"]))


MAX_BUILT = 32
"""Past this many simulators built, a worker starting an evaluation drops those of every other
configuration (a worker serves every run of a ``uavrl run --jobs 1``, each configuration and
layout its own world; an evaluation's own worlds are never dropped while it plays)."""


class EvalWorker:
    """The worker process and its pipe (the harness's handle; not an agent's): one
    :func:`evaluate_isolated` after another through it, then :meth:`close` (also a context
    manager)."""

    def __init__(self) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-I", "-m", "uavrl.experiments.eval_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )

    def call(
        self, meta: dict[str, Any], arrays: dict[str, NDArray[Any]] | None = None
    ) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        assert self._proc.stdin is not None and self._proc.stdout is not None
        try:
            write_message(self._proc.stdin, meta, arrays)
            reply, out = read_message(self._proc.stdout)
        except (OSError, EOFError, ValueError) as exc:
            raise IsolationError(f"evaluation worker: the pipe failed: {exc}") from None
        if reply.get("error"):
            raise IsolationError(f"evaluation worker: {reply['error']}")
        return reply, out

    def __enter__(self) -> EvalWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the worker (it exits when its pipe closes)."""
        for stream in (self._proc.stdin, self._proc.stdout):
            if stream is not None:
                stream.close()
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


# ----------------------------------------------------------------------------- the worker's side
class _Evaluation:
    """The worker's state: the layouts, the episode being played, the records so far."""

    def __init__(self, start: dict[str, Any], sims: dict[tuple[str, int], Any] | None = None) -> None:
        from uavrl.core.config import from_dict

        self.config = from_dict(start["config"])
        self._config_key = json.dumps(start["config"], sort_keys=True)
        self._built: dict[tuple[str, int], Any] = {} if sims is None else sims
        if len(self._built) > MAX_BUILT:  # a worker serving many runs: keep this config's worlds
            for key in [k for k in self._built if k[0] != self._config_key]:
                del self._built[key]
        self.lockstep = bool(start.get("lockstep", False))
        self.round = -1  # lockstep: the episode index being played
        self.live: list[bool] = []
        self.episodes = int(start["episodes"])
        self.seeds = [int(s) for s in start["episode_seeds"]]
        self.mode = str(start["mode"])
        self.split_seed: int | None = None
        if "fresh" in start:
            f = start["fresh"]
            self.split_seed = secrets.randbits(63)
            split = FreshSplit(int(f["n"]), tuple(int(k) for k in f["exclude"]), int(f["n_uavs"]))
            self.layouts = draw_fresh_layouts(self.config, split, self.split_seed)
        else:
            self.layouts = [int(k) for k in start["layouts"]]
        if self.episodes < 1 or len(self.seeds) != self.episodes or not self.layouts:
            raise ValueError("at least one layout, one episode and one seed per episode")
        self.next_index, self.steps, self.sim, self.n_uavs = 0, 0, None, 0
        self.layout = -1
        self.records: list[dict[str, Any]] = []
        self.in_episode = False
        self._t0s: list[float] = []
        self._still: dict[int, dict[str, NDArray[Any]]] = {}  # each world's STILL arrays last sent

    def _build(self, layout: int) -> Any:
        """Layout ``layout``'s simulator, built once per worker and configuration (see
        :data:`MAX_BUILT`)."""
        from uavrl.engine.simulator import Simulator
        from uavrl.world.scenario import make_scenario

        key = (self._config_key, int(layout))
        if key not in self._built:
            self._built[key] = Simulator(scenario=make_scenario(self.config, layout), record_trajectory=False)
        return self._built[key]

    def _sim(self, layout: int) -> Any:
        if layout != self.layout:
            self.sim = self._build(layout)
            self.layout = layout
        return self.sim

    def state(
        self, sim: Any = None, world: int = 0, reset: bool = False
    ) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The message of ``sim``'s state now (``world``: its index in a lockstep round); the
        :data:`STILL` arrays only at a ``reset`` or when they changed since last sent."""
        from uavrl.engine.observation import observe

        sim = self.sim if sim is None else sim
        arrays = TaskView.of(sim).to_arrays()
        last = self._still.setdefault(world, {})
        for name in STILL:
            if not reset and name in last and np.array_equal(last[name], arrays[name]):
                del arrays[name]
            else:
                last[name] = arrays[name]
        arrays["obs"] = observe(sim, self.mode)
        arrays["rewards"] = np.asarray(sim.rewards, dtype=np.float64)
        return {"done": bool(sim.done)}, arrays

    # -- lockstep: episode k of every layout at once ---------------------------------------------
    def _round_state(self, reset: bool = False) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        arrays: dict[str, NDArray[Any]] = {}
        for j, layout in enumerate(self.layouts):
            if self.live[j] or reset:
                _, one = self.state(self._build(layout), j, reset)
                arrays.update({f"{j}.{k}": v for k, v in one.items()})
        return {"done": [not x for x in self.live]}, arrays

    def reset_round(self, k: int) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        if not self.lockstep or any(self.live) or k != self.round + 1 or k >= self.episodes:
            raise ValueError(f"round {k} out of order (next is {self.round + 1}, none being played)")
        self.round = k
        self.live, self._t0s = [], []
        for layout in self.layouts:
            sim = self._build(layout)
            self.n_uavs = sim.n_uavs
            sim.reset(seed=self.seeds[k])
            self.live.append(True)
            self._t0s.append(_clock())
        for j in range(len(self.layouts)):
            self._close_world(j)
        return self._round_state(reset=True)

    def step_round(self, arrays: dict[str, NDArray[Any]]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        from uavrl.world.grid import N_ACTIONS

        if not self.lockstep or not any(self.live):
            raise ValueError("step outside an episode")
        want = {f"{j}.action" for j, alive in enumerate(self.live) if alive}
        if set(arrays) != want:
            raise ValueError(f"a lockstep step needs exactly the actions {sorted(want)}")
        for j, layout in enumerate(self.layouts):
            if not self.live[j]:
                continue
            sim, a = self._build(layout), np.asarray(arrays[f"{j}.action"])
            if a.shape != (sim.n_uavs,) or a.dtype != np.int64 or a.min() < 0 or a.max() >= N_ACTIONS:
                raise ValueError(f"action of shape {a.shape}: {sim.n_uavs} integers in [0, {N_ACTIONS})")
            sim.step(a)
            self.steps += 1
            self._close_world(j)
        return self._round_state()

    def _close_world(self, j: int) -> None:
        sim = self._build(self.layouts[j])
        if self.live[j] and sim.done:
            rec = EpisodeRecord.from_simulator(sim, self.round + 1, sim.stats.steps, self._t0s[j])
            self.records.append({"index": j * self.episodes + self.round, **_record_row(rec)})
            self.live[j] = False

    def reset(self, index: int) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        total = len(self.layouts) * self.episodes
        if self.lockstep or self.in_episode or index != self.next_index or index >= total:
            raise ValueError(
                f"reset {index} out of order (next is {self.next_index}, none inside an episode)"
            )
        sim = self._sim(self.layouts[index // self.episodes])
        self.n_uavs = sim.n_uavs
        sim.reset(seed=self.seeds[index % self.episodes])
        self.next_index += 1
        self.in_episode = True
        self._t0 = _clock()
        self._close_if_done()
        return self.state(reset=True)

    def step(self, action: NDArray[Any]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        from uavrl.world.grid import N_ACTIONS

        sim = self.sim
        if self.lockstep or not self.in_episode or sim is None:
            raise ValueError("step outside an episode")
        a = np.asarray(action)
        if a.shape != (sim.n_uavs,) or a.dtype != np.int64 or a.min() < 0 or a.max() >= N_ACTIONS:
            raise ValueError(f"action of shape {a.shape}: {sim.n_uavs} integers in [0, {N_ACTIONS})")
        sim.step(a)
        self.steps += 1
        self._close_if_done()
        return self.state()

    def _close_if_done(self) -> None:
        sim = self.sim
        if not sim.done:
            return
        rec = EpisodeRecord.from_simulator(
            sim, (self.next_index - 1) % self.episodes + 1, sim.stats.steps, self._t0
        )
        self.records.append({"index": self.next_index - 1, **_record_row(rec)})
        self.in_episode = False

    def finish(self, steps_sent: int) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        total = len(self.layouts) * self.episodes
        if self.in_episode or any(self.live) or len(self.records) != total:
            raise ValueError(f"finish after {len(self.records)} of {total} episodes")
        if int(steps_sent) != self.steps:
            raise ValueError(
                f"the worker played {self.steps} steps where the harness sent {steps_sent}: "
                "its pipe was driven from outside the harness"
            )
        meta = {
            "layouts": self.layouts,
            "records": [
                {k: v for k, v in r.items() if k != "index"} for r in sorted(self.records, key=_index)
            ],
            "split_seed": self.split_seed,
            "n_uavs": self.n_uavs,
        }
        return meta, {}


def _record_row(rec: EpisodeRecord) -> dict[str, Any]:
    return {
        "episode": rec.episode,
        "steps": rec.steps,
        "system_reward": rec.system_reward,
        "success": rec.success,
        "coverage_final": rec.coverage_final,
        "coverage_best": rec.coverage_best,
        "tbs_rate_loss": rec.tbs_rate_loss,
        "wall_time_s": rec.wall_time_s,
        "uav_rewards": [float(v) for v in rec.uav_rewards],
    }


def _index(row: dict[str, Any]) -> int:
    return int(row["index"])


def _clock() -> float:
    import time

    return time.perf_counter()


def serve(inp: IO[bytes], out: IO[bytes]) -> None:
    """The worker's loop: answer every message until the pipe closes (after ``finish``, the next
    ``start`` begins another evaluation); the first bad message ends it with one line naming what
    was wrong."""
    evaluation: _Evaluation | None = None
    sims: dict[tuple[str, int], Any] = {}  # every layout's simulator, built once
    while True:
        try:
            meta, arrays = read_message(inp)
        except EOFError:
            return
        try:
            op = meta.get("op")
            if op == "start" and evaluation is None:
                evaluation = _Evaluation(meta, sims)
                total = len(evaluation.layouts) * evaluation.episodes
                write_message(out, {"n_episodes": total, "n_layouts": len(evaluation.layouts)})
            elif op == "reset" and evaluation is not None:
                write_message(out, *evaluation.reset(int(meta["index"])))
            elif op == "step" and evaluation is not None:
                write_message(out, *evaluation.step(arrays["action"]))
            elif op == "reset_round" and evaluation is not None:
                write_message(out, *evaluation.reset_round(int(meta["round"])))
            elif op == "step_round" and evaluation is not None:
                write_message(out, *evaluation.step_round(arrays))
            elif op == "finish" and evaluation is not None:
                write_message(out, *evaluation.finish(int(meta["steps_sent"])))
                evaluation = None
            else:
                raise ValueError(f"unexpected message {op!r}")
        except Exception as exc:  # noqa: BLE001 - any failure is one line back to the harness
            write_message(out, {"error": f"{type(exc).__name__}: {exc}"})
            return


def main() -> None:
    """Serve on the original stdin/stdout; anything else printed goes to stderr.

    Ctrl-C is the harness's to handle: a terminal sends SIGINT to the whole process group, and the
    worker (idle between a run's evaluations, or inside one) ignores it; it ends when its pipe
    closes, as the harness's process ends or closes it."""
    serve_stdio(serve)


if __name__ == "__main__":
    main()
