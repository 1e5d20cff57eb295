"""Launchers: run many specs on a local process pool (default), on Ray (the ``ray`` extra) or
through submitit (the ``slurm`` extra: Slurm, or its local executor for a test).

:func:`launch` runs the RunSpecs of ``uavrl run``; :func:`map_runs` is the same machinery for any
picklable function of one spec (the leaderboard's runs), so every command launches the same way.

Before anything runs, every run directory is checked (new, resumable, or to overwrite), so a
refused directory stops the whole launch with nothing written. Each run is independent and
seeded by its spec alone, so the results do not depend on the launcher or on ``--jobs``.

Pool workers die with their parent: each asks the kernel for SIGKILL when the parent dies
(``PR_SET_PDEATHSIG`` on Linux) and a watchdog thread checks the parent PID twice a second
elsewhere, so killing ``uavrl run`` never leaves workers writing beside a later ``--resume``
(which would be refused anyway: every run holds its directory's lock).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from uavrl.agents import registry
from uavrl.experiments.progress import Progress
from uavrl.experiments.runner import STOP, SharedWorker, check_run_dir, fault, run_one
from uavrl.experiments.spec import RunSpec

from uavrl.core.errors import ConfigError, RunError, UavrlError
from uavrl.engine.simulator import Simulator
from uavrl.world.scenario import make_scenario

LAUNCHERS = ("local", "ray", "submitit")
SUBMITIT_CLUSTERS = ("auto", "slurm", "local", "debug")
"""submitit's executors: ``auto`` (Slurm where there is one, else local), ``local`` (one process
per job on this machine), ``debug`` (in this process)."""


def precheck(runs: Sequence[RunSpec]) -> None:
    """Raise ConfigError for the first run whose directory may not be used, whose scenario has
    nothing to serve or whose agent refuses its hyperparameters, before any run starts."""
    sims: dict[tuple[str, int], Simulator] = {}
    agents_seen = set()
    for spec in runs:
        check_run_dir(spec)
        key = (spec.scenario.name, spec.scenario.scenario_seed)
        if key not in sims:
            cfg = spec.scenario.config(spec.seed)
            sims[key] = Simulator(
                scenario=make_scenario(cfg, spec.scenario.scenario_seed), record_trajectory=False
            )
        if (key, spec.agent.label) not in agents_seen:
            agents_seen.add((key, spec.agent.label))
            world = functools.partial(lambda sim: sim, sims[key])
            registry.make_barred(spec.agent.name, world, spec.agent.params, spec.seed)


def die_with_parent(parent_pid: int) -> None:
    """Make this process end when ``parent_pid`` does (kernel signal where there is one, and a
    watchdog thread in any case)."""
    import signal
    import threading
    import time

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if os.getppid() != parent_pid:  # the parent died before the request
        os.kill(os.getpid(), signal.SIGKILL)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="uavrl-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int) -> None:
    die_with_parent(parent_pid)
    STOP.serve_worker()  # Ctrl-C: the worker's run stops at the end of its episode, checkpointed
    # one thread per process: runs use the cores side by side, and timings stay comparable
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def run_local(
    runs: Sequence[Any],
    jobs: int = 1,
    show_progress: bool = True,
    fn: Callable[[Any], dict[str, Any]] = run_one,
) -> list[dict[str, Any]]:
    """``fn`` of every spec on this machine, ``jobs`` processes at a time (1: in this process).

    Progress: runs done / total with an ETA (a bar on a terminal; otherwise a line per finished
    run and, while runs are going, one every ``UAVRL_PROGRESS_EVERY_S`` seconds). The ETA weighs
    each run by the episodes it has to train (a finished run none), so short baseline runs
    finishing first do not make it wildly optimistic, nor long ones pessimistic; the pool starts
    the longest runs first, so the last minutes are not one long run alone.

    Ctrl-C: each run stops at the end of its episode, committed and checkpointed; runs not
    started yet are not started.
    """
    work = [_work(r) for r in runs]
    bar = Progress(
        len(runs),
        "runs",
        unit="run",
        enabled=show_progress,
        work_total=float(sum(work)) or None,
        parallel=min(jobs, len(runs)) or 1,
    )
    if jobs == 1:
        results = []
        with SharedWorker() as shared:  # one evaluation worker for all the runs done here
            for r, w in zip(runs, work):
                results.append(run_one(r, show_progress, shared) if fn is run_one else fn(r))
                bar.update(1, work=w, seconds=_seconds(results[-1]))
                if not bar.tty:
                    bar.log(only_if_changed=True)
        bar.close()
        return results
    ctx = multiprocessing.get_context("spawn")
    results: list[dict[str, Any]] = [{} for _ in runs]
    order = sorted(range(len(runs)), key=lambda k: -work[k])  # the longest first
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
    ) as pool:
        futures = {pool.submit(fn, runs[k]): k for k in order}
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, timeout=bar.every_s or None, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        results[futures[fut]] = fut.result()
                    except BrokenProcessPool:
                        raise RunError("of the pool", WORKER_DIED) from None
                    bar.update(1, work=work[futures[fut]], seconds=_seconds(results[futures[fut]]))
                if show_progress and not bar.tty:  # a line per finished run, a heartbeat on a timeout
                    bar.log(only_if_changed=bool(finished))
        except KeyboardInterrupt:  # the workers got the same Ctrl-C: they commit and stop
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    bar.close()
    return results


def _seconds(status: Any) -> float:
    """A finished run's own training wall-clock (s), 0 when its status does not say."""
    value = status.get("wall_time_s") if isinstance(status, dict) else None
    return float(value) if isinstance(value, (int, float)) and value > 0 else 0.0


def _work(spec: Any) -> int:
    """The episodes ``spec`` has left to train, roughly: 0 for a finished run, else its budget
    (1 for a spec that is not a RunSpec)."""
    if not isinstance(spec, RunSpec):
        return max(int(getattr(spec, "episodes", 1) or 1), 1)
    try:
        return 0 if check_run_dir(spec) == "skip" else int(spec.episodes)
    except UavrlError:
        return int(spec.episodes)


def _apply(fn: Callable[[Any], dict[str, Any]], spec: Any) -> dict[str, Any]:
    return fn(spec)


def _apply_beside(fn: Callable[[Any], dict[str, Any]], spec: Any, driver_pid: int) -> dict[str, Any]:
    """``fn(spec)`` in a job on the driver's machine (submitit's local executor), ended when the
    driver process is: its jobs are not its children, so nothing else stops them."""
    watch_pid(driver_pid)
    return fn(spec)


def watch_pid(pid: int) -> None:
    """SIGKILL this process when process ``pid`` ends (a watchdog thread, twice a second)."""
    import signal
    import threading
    import time

    def alive() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # pragma: no cover - another user's process of that id
            return True
        return True

    if not alive():
        os.kill(os.getpid(), signal.SIGKILL)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if not alive():
                os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="uavrl-driver-watch", daemon=True).start()


WORKER_DIED = "a worker process died (killed?); the runs it finished are kept"


def run_ray(
    runs: Sequence[Any],
    jobs: int = 1,
    address: str | None = None,
    fn: Callable[[Any], dict[str, Any]] = run_one,
) -> list[dict[str, Any]]:
    """``fn`` of every spec as Ray tasks: on the cluster at ``address``, or on a local Ray instance
    of ``jobs`` CPUs.

    A task whose worker dies is not retried (``max_retries=0``): the sweep stops as the pool's
    does, and ``--resume`` runs what is left, so every launcher behaves alike. An error raised in a
    task is raised here as itself."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--launcher", "ray", "installed Ray: pip install 'uavrl[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_apply)
        try:
            return ray.get([task.remote(fn, r) for r in runs])
        except ray.exceptions.RayTaskError as err:
            cause = getattr(err, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError):
            raise RunError("of the Ray tasks", WORKER_DIED) from None
    finally:
        if started_here:
            ray.shutdown()


def run_submitit(
    runs: Sequence[Any],
    fn: Callable[[Any], dict[str, Any]],
    folder: Path,
    jobs: int = 1,
    cluster: str = "auto",
    timeout_min: int = 24 * 60,
) -> list[dict[str, Any]]:
    """``fn`` of every spec as submitit jobs (logs and pickles under ``folder``): a Slurm array
    (``jobs`` at a time) or, with ``cluster="local"``, ``jobs`` processes at a time here."""
    try:
        import submitit
    except ImportError:
        raise ConfigError(
            "--launcher", "submitit", "installed submitit: pip install 'uavrl[slurm]'"
        ) from None
    if cluster not in SUBMITIT_CLUSTERS:
        raise ConfigError("--submitit-cluster", cluster, "one of: " + ", ".join(SUBMITIT_CLUSTERS))
    executor = submitit.AutoExecutor(folder=str(folder), cluster=None if cluster == "auto" else cluster)
    executor.update_parameters(timeout_min=timeout_min, cpus_per_task=1)
    if executor.cluster == "slurm":
        executor.update_parameters(slurm_array_parallelism=jobs)
        return _results(executor.map_array(_apply, [fn] * len(runs), list(runs)), submitit)
    results: list[dict[str, Any]] = []
    for start in range(0, len(runs), jobs):  # the local executor starts every job it is given
        batch = [executor.submit(_apply_beside, fn, r, os.getpid()) for r in runs[start : start + jobs]]
        results += _results(batch, submitit)
    return results


def _results(jobs: Sequence[Any], submitit: Any) -> list[dict[str, Any]]:
    """The jobs' results; a job whose process died (killed, out of time) or that raised, as a
    RunError of one line."""
    from submitit.core.utils import FailedJobError, UncompletedJobError

    out = []
    for job in jobs:
        try:
            out.append(job.result())
        except UncompletedJobError:
            raise RunError(f"submitit job {job.job_id}", WORKER_DIED) from None
        except FailedJobError as err:  # the job raised: its trace's last line says what
            lines = [line for line in str(err).splitlines() if line.strip()]
            raise RunError(f"submitit job {job.job_id}", lines[-1] if lines else WORKER_DIED) from None
    return out


def map_runs(
    fn: Callable[[Any], dict[str, Any]],
    runs: Sequence[Any],
    jobs: int = 1,
    launcher: str = "local",
    address: str | None = None,
    folder: Path | None = None,
    cluster: str = "auto",
    show_progress: bool = True,
) -> list[dict[str, Any]]:
    """``fn`` of every spec through ``launcher``, results in the order of ``runs``.

    ``fn`` must be picklable (a module-level function or a :func:`functools.partial` of one) and
    depend on its spec alone, so the launcher changes nothing in the results.
    """
    if launcher not in LAUNCHERS:
        raise ConfigError("--launcher", launcher, "one of: " + ", ".join(LAUNCHERS))
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError("--jobs", jobs, "an integer >= 1")
    if launcher == "ray":
        return run_ray(runs, jobs, address, fn=fn)
    if launcher == "submitit":
        return run_submitit(runs, fn, Path(folder or "submitit"), jobs, cluster)
    return run_local(runs, jobs, show_progress, fn=fn)


def launch(
    runs: Sequence[RunSpec],
    jobs: int = 1,
    launcher: str = "local",
    address: str | None = None,
    show_progress: bool = True,
    cluster: str = "auto",
    before_start: Callable[[], Any] | None = None,
) -> list[dict[str, Any]]:
    """Check, then run, every spec (``cluster``: submitit's executor, :data:`SUBMITIT_CLUSTERS`).
    ``before_start`` is called once every run is checked and before the first starts (``uavrl
    run`` writes its sweep plan there)."""
    if launcher not in LAUNCHERS:
        raise ConfigError("--launcher", launcher, "one of: " + ", ".join(LAUNCHERS))
    if not isinstance(jobs, int) or jobs < 1:
        raise ConfigError("--jobs", jobs, "an integer >= 1")
    precheck(runs)
    if before_start is not None:
        before_start()
    fault("kill-before-workers", 0)  # test-only: the plan is written, no run has started
    folder = Path(runs[0].output) / "submitit" if runs else None
    return map_runs(run_one, runs, jobs, launcher, address, folder, cluster, show_progress)
