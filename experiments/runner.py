"""One run: train an agent on a scenario for a seed, evaluate it, log everything to its directory.

A run directory holds:

- ``config.yaml`` (the resolved config), ``run_spec.json`` and ``command.txt`` (how to redo it);
- ``episodes.csv`` (one row per training episode) and ``eval.csv`` (one row per evaluation episode);
- ``tb/`` (TensorBoard events; SB3's own tags in ``tb/sb3``);
- ``checkpoint/<episodes>/`` (the agent's state to resume) and ``checkpoint/commit.json``;
- ``agent.*`` (the trained agent), ``run.json`` (status, episodes done, wall-clock), and while
  the run is written ``.lock`` (removed when it ends).

**One commit point per checkpoint.** A checkpoint writes the CSVs (every row so far), then the
agent's state (tables or tensors, RNG states, counters) into a new ``checkpoint/<episodes>/``
directory, flushes TensorBoard, and only then replaces ``checkpoint/commit.json`` (fsynced,
renamed). That file names the checkpoint, its episode count, the number of CSV rows that belong
to it and the wall-clock so far: it is the commit. ``--resume`` restores the last commit and drops
any row, TensorBoard step or checkpoint written after it, so a run killed at any moment
(between the agent's write and the commit included) resumes with every episode recorded exactly
once. A run is ``finished`` only when the commit says so, which is written after every planned
episode, the final evaluation and the agent file are on disk. A failed write stops the run with
:class:`~uavrl.core.errors.RunError` (exit status 1), its last commit intact.

**One writer per run directory**: the whole run holds an OS lock (:mod:`uavrl.experiments.lock`); a
second writer is refused naming the PID that holds it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from uavrl.agents import env_process, registry
from uavrl.agents.base import Agent, EpisodeRecord, agent_seal, run_episode
from uavrl.agents.devices import agent_params, apply_torch
from uavrl.agents.tracks import is_planning
from uavrl.experiments import records
from uavrl.experiments.eval_worker import EvalWorker, evaluate_isolated
from uavrl.experiments.lock import LOCK_FILE, RunLock, holder
from uavrl.experiments.progress import Progress, RunningMean
from uavrl.experiments.spec import RunSpec, compare_runs, spec_from_json

from uavrl.core.config import save_yaml
from uavrl.core.errors import ConfigError, FileError, RunError, UavrlError
from uavrl.core.io import atomic_write_text, check_output_dir, fsync_dir
from uavrl.core.loaders import read_json
from uavrl.engine.simulator import Simulator
from uavrl.world.scenario import make_scenario

EVAL_SEED_BASE = 1_000_000
"""Evaluation episode k of every run and agent uses seed EVAL_SEED_BASE + k: the same episodes."""
CHECKPOINT_DIR = "checkpoint"
COMMIT_FILE = "commit.json"
SPEC_FILE = "run_spec.json"
FAULT_ENV = "UAVRL_TEST_FAULT"
"""Test-only fault injection: ``kill-in-checkpoint-gap:E`` (SIGKILL between the agent's checkpoint
at episode E and its commit), ``pause-in-checkpoint-gap:E`` (SIGSTOP there, the lock held) or
``fail-write:E`` (the checkpoint at episode E fails to write, as on a full disk)."""


class Interrupted(UavrlError):
    """A run stopped by Ctrl-C (SIGINT) or SIGTERM: what it kept, and where (exit status 130).

    ``run.json`` says ``interrupted``; the last commit (a checkpoint taken at the interrupt where
    the agent writes checkpoints) is what ``--resume`` continues from.
    """

    exit_status = 130
    label = "interrupted"

    def __init__(self, run_dir: object, done: int, planned: int, checkpoint: object | None) -> None:
        self.run_dir, self.done, self.planned = str(run_dir), int(done), int(planned)
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        kept = (
            f"checkpoint at {self.checkpoint}"
            if self.checkpoint is not None
            else "no checkpoint (this agent cannot resume mid-run: --resume starts it again)"
        )
        super().__init__(f"run {self.run_dir} stopped after {self.done} of {self.planned} episodes; {kept}")

    def __reduce__(self):
        return (type(self), (self.run_dir, self.done, self.planned, self.checkpoint))


class StopRequest:
    """Ctrl-C while runs train: the first SIGINT asks the run to stop at the end of the episode
    being played (where it is committed and checkpointed), a second one interrupts at once.

    One per process (:data:`STOP`). In the main process it is armed for each run and cleared when
    armed again; a pool worker (:meth:`serve_worker`) keeps it for its whole life, so a worker that
    was asked to stop starts no further run.
    """

    def __init__(self) -> None:
        self.requested = False
        self.worker = False

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "stopping at the end of this episode (Ctrl-C again to stop at once)", file=sys.stderr, flush=True
        )

    def serve_worker(self) -> None:
        """Handle SIGINT for the rest of this (pool worker) process."""
        self.worker = True
        signal.signal(signal.SIGINT, self._handler)

    @contextlib.contextmanager
    def armed(self) -> Iterator[StopRequest]:
        """Handle SIGINT while the block runs (main thread only; elsewhere nothing changes)."""
        import threading

        if self.worker or threading.current_thread() is not threading.main_thread():
            yield self
            return
        self.requested = False
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


STOP = StopRequest()
"""This process's stop request (see :class:`StopRequest`)."""


def eval_seed(k: int) -> int:
    return EVAL_SEED_BASE + k


def read_commit(run_dir: Path) -> dict[str, Any] | None:
    """The run's last commit (None when nothing was committed); a corrupt one is a FileError."""
    path = Path(run_dir) / CHECKPOINT_DIR / COMMIT_FILE
    if not path.exists():
        return None
    data = read_json(path, "checkpoint commit", dict)
    ints = ("episodes", "episode_rows", "eval_rows")
    ok = all(
        isinstance(data.get(k), int) and not isinstance(data.get(k), bool) and data[k] >= 0 for k in ints
    )
    ok = ok and isinstance(data.get("finished"), bool) and data["episode_rows"] == data["episodes"]
    ok = ok and (data.get("checkpoint") is None or _safe_name(data.get("checkpoint")))
    wall = data.get("wall_time_s")
    ok = ok and isinstance(wall, (int, float)) and not isinstance(wall, bool) and math.isfinite(wall)
    if not ok:
        raise FileError("checkpoint commit", path, "fields of the wrong type or range", "a commit by uavrl")
    return data


def _safe_name(name: Any) -> bool:
    return isinstance(name, str) and name.isdigit() and len(name) <= 12


def _has_run(run_dir: Path) -> bool:
    return run_dir.exists() and any(p.name != LOCK_FILE for p in run_dir.iterdir())


def check_run_dir(spec: RunSpec, locked: bool = False) -> str:
    """What to do with the run's directory: ``"new"``, ``"resume"``, ``"skip"`` or ``"overwrite"``.

    Raises ConfigError when the path cannot be a run directory, when another process holds the
    run's lock, when the directory holds a run and neither resume nor overwrite was asked, and
    when ``--resume`` names a run of another config, agent, parameters or seed (naming the first
    field that differs). Writes nothing. ``locked``: this process holds the run's lock already.
    """
    run_dir = spec.run_dir
    check_output_dir("run directory", run_dir)
    if not _has_run(run_dir):
        return "new"
    pid = None if locked else holder(run_dir)
    if pid is not None:
        raise ConfigError(
            "run directory",
            str(run_dir),
            f"a directory no other process is writing (PID {pid} holds its lock)",
        )
    if spec.overwrite:
        return "overwrite"
    if not spec.resume:
        raise ConfigError(
            "run directory",
            str(run_dir),
            "a directory that does not exist yet (pass --resume to continue it, --overwrite to replace it)",
        )
    spec_file = run_dir / SPEC_FILE
    if spec_file.exists():
        stored = spec_from_json(read_json(spec_file, SPEC_FILE, dict), str(spec_file))
        compare_runs(stored, spec)
    commit = read_commit(run_dir)
    if commit is not None and commit["finished"] and commit["episodes"] >= spec.episodes:
        committed_rows(run_dir, commit)  # a finished run's CSVs cut short are refused, not reported
        return "skip"
    return "resume"


def committed_rows(
    run_dir: Path, commit: dict[str, Any]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The episode and evaluation rows ``commit`` covers; FileError if either CSV holds fewer."""
    out = []
    for name, want in ((records.EPISODES_FILE, commit["episodes"]), (records.EVAL_FILE, commit["eval_rows"])):
        rows = records.read_csv(run_dir / name)[:want]
        if len(rows) != want:
            raise FileError(
                name,
                run_dir / name,
                f"{len(rows)} rows where its checkpoint commit has {want}",
                "an untouched run (--overwrite trains it again)",
            )
        out.append(rows)
    return out[0], out[1]


def evaluate(agent: Agent, sim: Simulator, episodes: int, train_episode: int) -> list[dict[str, Any]]:
    """Greedy evaluation episodes (seeds ``eval_seed(k)``, the same for every agent), in this
    process (the planning track's; the learning track's is :func:`evaluate_learning`)."""
    rows = []
    t0 = time.perf_counter()
    for k in range(episodes):
        run_episode(agent, sim, seed=eval_seed(k))
        rec = EpisodeRecord.from_simulator(sim, k + 1, sim.stats.steps, t0)
        rows.append(records.eval_row(train_episode, k, eval_seed(k), rec))
    return rows


def evaluate_learning(
    agent: Agent,
    config: Any,
    layout: int,
    episodes: int,
    train_episode: int,
    worker: EvalWorker | None = None,
) -> list[dict[str, Any]]:
    """The same episodes as :func:`evaluate` for a learning-track agent, with the evaluation world
    in a worker process (:mod:`uavrl.experiments.eval_worker`): the agent is handed observations
    and TaskViews only. ``worker``: one kept open by the caller (None: one for this call)."""
    seeds = [eval_seed(k) for k in range(episodes)]
    result = evaluate_isolated(agent, config, [layout], episodes, seeds, worker)
    return [records.eval_row(train_episode, k, seeds[k], rec) for k, rec in enumerate(result.records[0])]


class SharedWorker:
    """One evaluation worker for the runs one process does one after another (``uavrl run --jobs
    1``): started at the first learning-track evaluation of any of them, so its interpreter and
    imports are paid once, not once a run; :meth:`close` ends it. A run that ends with an error
    :meth:`discard` s it (it may be left inside an evaluation); the next run starts a new one."""

    def __init__(self) -> None:
        self._worker: EvalWorker | None = None

    def get(self) -> EvalWorker:
        """The worker, started when there is none."""
        if self._worker is None:
            self._worker = EvalWorker()
        return self._worker

    def discard(self) -> None:
        """End the worker now, if one was started."""
        if self._worker is not None:
            worker, self._worker = self._worker, None
            worker.close()

    close = discard

    def __enter__(self) -> SharedWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Evaluator:
    """A run's evaluation, ``(agent, episodes, train_episode) -> evaluation rows``, in this process
    (the planning track) or in one evaluation worker for the whole run (the learning track: started
    at the first evaluation, so its interpreter, imports and evaluation world are built once a run,
    not once an evaluation, and ended by :meth:`close`). With a ``shared`` worker the run uses that
    one (started by whichever run needs it first) and leaves it running for the next run; one
    that ends with an error (``close(failed=True)``) discards it."""

    def __init__(
        self, agent: Agent, spec: RunSpec, cfg: Any, train_sim: Any, shared: SharedWorker | None = None
    ) -> None:
        self._eval_sim: Simulator | None = None
        if is_planning(agent):
            self._eval_sim = Simulator(
                scenario=train_sim.scenario, deployment=train_sim.deployment, record_trajectory=False
            )
        self._cfg = cfg
        self._layout = spec.scenario.scenario_seed
        self._own = SharedWorker() if shared is None else None
        self._slot = self._own or shared

    def __call__(self, agent: Agent, episodes: int, train_episode: int) -> list[dict[str, Any]]:
        if self._eval_sim is not None:
            return evaluate(agent, self._eval_sim, episodes, train_episode)
        worker = self._slot.get()
        return evaluate_learning(agent, self._cfg, self._layout, episodes, train_episode, worker)

    def close(self, failed: bool = False) -> None:
        """End the run's own evaluation worker, if one was started (a shared one: only when the run
        ``failed``)."""
        if self._own is not None or failed:
            self._slot.discard()


def training_world(cfg: Any, layout: int) -> Simulator:
    """The training simulator of a run: ``cfg``'s scenario of UE layout ``layout``."""
    return Simulator(scenario=make_scenario(cfg, layout), record_trajectory=False)


def _due(episode: int, every: int) -> bool:
    return every > 0 and episode % every == 0


def fault(point: str, episodes: int) -> None:
    """The test-only fault hook (see FAULT_ENV)."""
    want = os.environ.get(FAULT_ENV)
    if not want or want != f"{point}:{episodes}":
        return
    if point.startswith("kill-"):
        os.kill(os.getpid(), signal.SIGKILL)
    if point == "pause-in-checkpoint-gap":
        os.kill(os.getpid(), signal.SIGSTOP)  # holds the lock until SIGCONT
    if point == "fail-write":
        raise OSError(28, "No space left on device (injected)", "episodes.csv")


def _clear(run_dir: Path) -> None:
    """Remove everything in ``run_dir`` but its lock file."""
    for p in run_dir.iterdir():
        if p.name == LOCK_FILE:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def run_one(spec: RunSpec, show_progress: bool = False, shared: SharedWorker | None = None) -> dict[str, Any]:
    """Do one run (or resume it); returns its final status. ``shared``: the evaluation worker of
    the runs this process does one after another (:class:`SharedWorker`; default: the run's own).

    Raises ConfigError (bad input, nothing written), FileError (a corrupt run directory) or
    RunError (a write failed while running; the last commit is intact).
    """
    action = check_run_dir(spec)
    run_dir = spec.run_dir
    if STOP.worker and STOP.requested:  # a pool worker told to stop starts nothing new
        raise _interrupted(spec)
    if action == "skip" and _status_agrees(run_dir):
        return records.read_status(run_dir)
    # build everything first: a bad config or hyperparameter fails before anything is written
    cfg = spec.scenario.config(spec.seed)
    torch_meta = apply_torch(spec.device, spec.torch_threads)
    params = agent_params(
        registry.get(spec.agent.name), spec.agent.params, torch_meta["device"], spec.torch_threads
    )
    # the training world: handed to a planning-track agent; a learning-track agent gets its env
    # view, the world built inside it (no frame of the harness holds it)
    build = functools.partial(training_world, cfg, spec.scenario.scenario_seed)
    agent, train_sim = registry.make_for_training(spec.agent.name, build, params, spec.seed, spec.isolation)
    del build
    with agent_seal(agent):
        agent.plan(spec.episodes)
    run_eval = Evaluator(agent, spec, cfg, train_sim, shared)
    failed = True
    created = not run_dir.exists()
    lock = RunLock(run_dir).acquire()  # refused (naming the holder's PID) while another writes
    try:
        action = check_run_dir(spec, locked=True)  # again: another writer may have been first
        if action == "skip":
            if not _status_agrees(run_dir):  # run.json lost or edited: rewrite it from the commit
                commit = read_commit(run_dir)
                fields = _identity(spec, train_sim, torch_meta) | {
                    "status": "finished",
                    "episodes_planned": commit["episodes"],
                    "episodes_done": commit["episodes"],
                    "wall_time_s": commit["wall_time_s"],
                }
                records.write_status(run_dir, **fields)
            failed = False
            return records.read_status(run_dir)
        with STOP.armed() as stop:
            status = _train(spec, action, cfg, train_sim, run_eval, agent, show_progress, torch_meta, stop)
        failed = False
        return status
    except KeyboardInterrupt:  # a second Ctrl-C, or one outside the episodes: keep the last commit
        with _suppress_os():
            records.write_status(run_dir, status="interrupted")
        raise _interrupted(spec) from None
    except OSError as exc:
        with _suppress_os():
            records.write_status(run_dir, status="failed")
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        raise RunError(run_dir, f"a write failed: {exc.strerror or exc}{where}") from None
    except UavrlError:
        if created and not _has_run(run_dir):
            with _suppress_os():
                shutil.rmtree(run_dir)
        raise
    finally:
        run_eval.close(failed)
        env_process.close(train_sim)  # a process view's child (nothing for the others)
        lock.release(remove=True)


def _interrupted(spec: RunSpec) -> Interrupted:
    """What an interrupted run kept: its last commit's episodes and checkpoint."""
    try:
        commit = read_commit(spec.run_dir)
    except FileError:
        commit = None
    done = commit["episodes"] if commit else 0
    name = commit.get("checkpoint") if commit else None
    where = spec.run_dir / CHECKPOINT_DIR / name if name else None
    return Interrupted(spec.run_dir, done, spec.episodes, where)


class _suppress_os:
    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, *rest: Any) -> bool:
        return kind is not None and issubclass(kind, OSError)


@dataclasses.dataclass
class _RunState:
    """Where a run stands: the last commit (None: a fresh start), its rows and its clock."""

    commit: dict[str, Any] | None
    done: int = 0
    episode_rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    eval_rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    wall_before: float = 0.0


def _train(
    spec: RunSpec,
    action: str,
    cfg: Any,
    train_sim: Simulator,
    run_eval: Evaluator,
    agent: Agent,
    show_progress: bool,
    torch_meta: dict[str, Any],
    stop: StopRequest | None = None,
) -> dict[str, Any]:
    """Train (from the last commit on a resume), evaluate, commit; the run's final status.

    A stop request (Ctrl-C) ends training after the episode being played: the episodes so far
    are committed (with a checkpoint where the agent writes them), ``run.json`` says
    ``interrupted`` and :class:`Interrupted` is raised."""
    state = _restore(spec, action, agent)
    _write_run_files(spec, cfg, state.commit)
    agent.set_log_dir(spec.run_dir / "tb")
    # on a resume, TensorBoard drops every step after the commit (what the killed run wrote)
    tb = records.TensorBoardLog(spec.run_dir / "tb", purge_step=state.done + 1)
    _write_start_status(spec, train_sim, torch_meta, state)
    log = _RunLog(spec, agent, tb, state, _progress(spec, state.done, show_progress), stop)
    done = _learn(spec, agent, run_eval, log)
    if log.stop_requested() and done < spec.episodes:
        if done > (state.commit or {}).get("episodes", 0):  # nothing new: the last commit stands
            log.save_commit(done, finished=False)
        tb.close()
        records.write_status(spec.run_dir, status="interrupted")
        raise _interrupted(spec)
    if done < spec.episodes:
        log.save_commit(done, finished=False)
        tb.close()
        records.write_status(spec.run_dir, status="stopped")
        raise RunError(spec.run_dir, f"the agent stopped after {done} of {spec.episodes} episodes")
    with agent_seal(agent):
        agent.save(spec.run_dir / f"agent{agent.file_suffix}")
    log.save_commit(done, finished=True)
    tb.close()
    records.write_status(spec.run_dir, status="finished", finished_at=time.time())
    return records.read_status(spec.run_dir)


RUN_SUBDIRS = (CHECKPOINT_DIR, "tb")


def check_run_layout(run_dir: Path) -> None:
    """``checkpoint/`` and ``tb/`` of a run being resumed are real directories inside it (or
    absent): a symbolic link is never followed out of the run (a resume deletes old checkpoints
    and appends TensorBoard events), and a file in their place is refused before anything is
    written, with what to do (the run's status is left as it was)."""
    for name in RUN_SUBDIRS:
        path = Path(run_dir) / name
        if path.is_symlink():
            raise FileError(
                "run directory",
                path,
                f"{name}/ is a symbolic link (to {os.readlink(path)!r:.80})",
                f"a directory inside the run; remove the link (rm {path}) and resume again"
                + (" (the run then trains from zero)" if name == CHECKPOINT_DIR else ""),
            )
        if path.exists() and not path.is_dir():
            lost = " (the run then trains from zero)" if name == CHECKPOINT_DIR else ""
            raise FileError(
                "run directory",
                path,
                f"{name}/ is a file, not a directory",
                f"a directory; remove it (rm {path}) and resume again{lost}",
            )


DAMAGED = (ValueError, KeyError, TypeError, IndexError, AttributeError, EOFError, RuntimeError, OSError)
"""What an agent's ``restore`` raises on a damaged checkpoint (torch's unpickler, JSON, a count of
the wrong type or range): the resume then stops in one line instead of a traceback."""


def restore_checkpoint(agent: Agent, where: Path) -> None:
    """``agent.restore(where)``; a damaged checkpoint (empty, truncated, not the agent's, a field
    of the wrong type or range, a directory in a file's place) is a one-line FileError naming it."""
    try:
        with agent_seal(agent):
            agent.restore(where)
    except UavrlError:
        raise
    except DAMAGED as exc:
        detail = " ".join(str(exc).split())[:120]
        raise FileError(
            "checkpoint",
            where,
            f"damaged ({type(exc).__name__}{': ' + detail if detail else ''})",
            "the checkpoint the run wrote; it cannot be resumed: train the run again with --overwrite",
        ) from None


def _restore(spec: RunSpec, action: str, agent: Agent) -> _RunState:
    """The last commit restored into ``agent`` on a resume; otherwise an emptied run directory."""
    run_dir = spec.run_dir
    if action == "resume":
        check_run_layout(run_dir)
    commit = read_commit(run_dir) if action == "resume" else None
    if commit is not None and commit["checkpoint"] is None:
        commit = None  # an agent without checkpoints restarts from zero
    if commit is None:
        _clear(run_dir)  # a new run, an overwrite, or a resume with nothing committed
        return _RunState(None)
    where = run_dir / CHECKPOINT_DIR / commit["checkpoint"] / "agent"
    restore_checkpoint(agent, where)
    if getattr(agent, "episode", commit["episodes"]) > commit["episodes"]:
        raise FileError(
            "checkpoint",
            where,
            f"its counters are ahead of the commit ({agent.episode} episodes, the commit "
            f"{commit['episodes']})",
            "a checkpoint of its commit; it cannot be resumed: train the run again with --overwrite "
            "(uavrl train --out RUN --agent NAME --overwrite, or uavrl run EXPERIMENT.yaml --overwrite)",
        )
    episode_rows, eval_rows = committed_rows(run_dir, commit)
    return _RunState(commit, commit["episodes"], episode_rows, eval_rows, float(commit["wall_time_s"]))


def _write_run_files(spec: RunSpec, cfg: Any, commit: dict[str, Any] | None) -> None:
    """``config.yaml``, ``run_spec.json`` and (a new run's) ``command.txt``."""
    run_dir = spec.run_dir
    save_yaml(cfg, run_dir / "config.yaml")
    atomic_write_text(run_dir / SPEC_FILE, json.dumps(dataclasses.asdict(spec), indent=2, default=str))
    if not (run_dir / "command.txt").exists() or commit is None:
        atomic_write_text(run_dir / "command.txt", " ".join(sys.argv) + "\n")


def _write_start_status(spec: RunSpec, sim: Simulator, torch_meta: dict[str, Any], state: _RunState) -> None:
    """``run.json`` says ``running``, with everything that identifies the run."""
    commit = state.commit
    status = records.read_status(spec.run_dir) if commit is not None else {}
    extended = list(status.get("extended_from", []))
    if commit is not None and commit["finished"] and spec.episodes > state.done:
        extended.append(state.done)
    records.write_status(
        spec.run_dir,
        **_identity(spec, sim, torch_meta),
        status="running",
        episodes_done=state.done,
        extended_from=extended,
        wall_time_s=state.wall_before,
    )


def _identity(spec: RunSpec, sim: Simulator, torch_meta: dict[str, Any]) -> dict[str, Any]:
    """The fields of ``run.json`` that identify the run (written at its start, restored at a skip)."""
    return {
        "experiment": spec.experiment,
        "scenario": spec.scenario.name,
        "agent": spec.agent.label,
        "agent_name": spec.agent.name,
        "seed": spec.seed,
        "episodes_planned": spec.episodes,
        "n_uavs": sim.n_uavs,
        "task": spec.scenario.task,
        "task_hash": spec.scenario.task_hash,
        "layout": spec.scenario.scenario_seed,
        **torch_meta,
        **({"isolation": spec.isolation} if spec.isolation != "frame" else {}),
    }


def _status_agrees(run_dir: Path) -> bool:
    """Whether ``run.json`` says what the finished commit says (finished, its episodes)."""
    status, commit = records.read_status(run_dir), read_commit(run_dir)
    return (
        commit is not None
        and status.get("status") == "finished"
        and status.get("episodes_done") == commit["episodes"]
        and isinstance(status.get("n_uavs"), int)
    )


class _RunLog:
    """The run's records while it trains: a row, a TensorBoard step and a progress tick per
    episode, and the commit (CSVs, checkpoint, ``commit.json``) at each checkpoint."""

    def __init__(
        self,
        spec: RunSpec,
        agent: Agent,
        tb: Any,
        state: _RunState,
        bar: Progress,
        stop: StopRequest | None = None,
    ) -> None:
        self.spec, self.agent, self.tb, self.bar, self.stop = spec, agent, tb, bar, stop
        self.episode_rows, self.eval_rows = state.episode_rows, state.eval_rows
        self.wall_before = state.wall_before
        self.t_start = time.perf_counter()
        self.recent = RunningMean(50)

    def wall(self) -> float:
        """The run's clock (s): continues across chunks and resumes."""
        return self.wall_before + time.perf_counter() - self.t_start

    def on_episode(self, record: EpisodeRecord) -> bool:
        record.wall_time_s = self.wall()
        self.episode_rows.append(records.episode_row(record))
        self.tb.episode(record)
        means = self.recent.add(coverage=record.coverage_final, reward=record.system_reward)
        self.bar.update(1, **{f"{k} (mean of last 50)": v for k, v in means.items()})
        return not self.stop_requested()  # False: the agent stops after this episode

    def stop_requested(self) -> bool:
        """Whether Ctrl-C asked the run to stop."""
        return self.stop is not None and self.stop.requested

    def evaluation(self, rows: list[dict[str, Any]], done: int) -> None:
        self.eval_rows.extend(rows)
        self.tb.evaluation(done, rows)

    def save_commit(self, episodes: int, finished: bool) -> None:
        """Write every row so far and the agent's checkpoint, then the commit that names them."""
        run_dir = self.spec.run_dir
        ckpt = run_dir / CHECKPOINT_DIR
        fault("fail-write", episodes)
        records.write_csv(run_dir / records.EPISODES_FILE, self.episode_rows, records.EPISODE_COLUMNS)
        records.write_csv(run_dir / records.EVAL_FILE, self.eval_rows, records.EVAL_COLUMNS)
        name = None
        if self.agent.resumable:
            name = f"{episodes:09d}"
            target = ckpt / name
            if target.exists():  # left by a run killed before its commit
                shutil.rmtree(target)
            target.mkdir(parents=True)
            with agent_seal(self.agent):
                self.agent.checkpoint(target / "agent")
            fsync_dir(target)
        self.tb.flush()
        fault("kill-in-checkpoint-gap", episodes)
        fault("pause-in-checkpoint-gap", episodes)
        state = {
            "checkpoint": name,
            "episodes": episodes,
            "episode_rows": len(self.episode_rows),
            "eval_rows": len(self.eval_rows),
            "finished": finished,
            "wall_time_s": self.wall(),
        }
        atomic_write_text(ckpt / COMMIT_FILE, json.dumps(state, indent=2))  # the commit
        for old in ckpt.iterdir():
            if old.name == name:
                continue
            if old.is_symlink():  # never followed out of the run
                old.unlink()
            elif old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        records.write_status(run_dir, episodes_done=episodes, wall_time_s=state["wall_time_s"])


def _learn(spec: RunSpec, agent: Agent, run_eval: Evaluator, log: _RunLog) -> int:
    """Learn in chunks up to each evaluation and checkpoint; the episodes done at the end."""
    b = spec.budget
    done = len(log.episode_rows)
    stops = sorted(
        {spec.episodes}
        | {e for e in range(done + 1, spec.episodes) if _due(e, b.eval_every) or _due(e, b.checkpoint_every)}
    )
    try:
        for stop in stops:
            if stop <= done:
                continue
            agent.learn(stop, log.on_episode)
            done = len(log.episode_rows)
            log.bar.set_to(done)
            if log.stop_requested():
                break
            if (_due(done, b.eval_every) or done >= spec.episodes) and b.eval_episodes:
                log.evaluation(run_eval(agent, b.eval_episodes, done), done)
            if done < stop:  # the agent stopped early
                break
            if _due(done, b.checkpoint_every) and done < spec.episodes:
                log.save_commit(done, finished=False)
    finally:
        log.bar.close()
    return done


def _progress(spec: RunSpec, done: int, show: bool) -> Progress:
    """Per-episode progress: a bar on a terminal, a periodic line otherwise."""
    return Progress(
        spec.episodes,
        f"{spec.scenario.name}/{spec.agent.label}/seed{spec.seed}",
        unit="ep",
        initial=done,
        enabled=show,
    )
