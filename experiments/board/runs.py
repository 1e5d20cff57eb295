"""One leaderboard run: a pure function of its spec, written atomically, ending with a manifest.

A cell of the leaderboard (a task and an agent) is a list of :class:`BoardRun` specs, one per seed
and (``per-layout`` tasks) evaluation layout. :func:`execute` trains the agent from scratch:

- ``per-layout`` tasks: on the evaluation layout itself (the paper's protocol);
- ``per-episode`` tasks: on the task's training pool (a new layout every episode), evaluated on
  every evaluation layout of the spec (never seen in training; checked).

The budget is a list of points, in training episodes or in UAV transitions (one UAV's step; a
joint step of N UAVs is N transitions): the agent trains up to each point in turn and is evaluated
there with the task's evaluation episodes. Both counts are recorded at every point. The point with
the best mean metric is evaluated again with ``absolute_factor`` times the episodes (marl-eval's
*absolute metric*); non-learning agents play one training episode.

The run writes ``result.json`` (deterministic given the spec: no timings in it) and then
``manifest.json`` (:mod:`.manifest`) into a private staging folder and renames it into place, so a
run directory either holds a finished run or does not exist; :func:`finished` reads one back when
its manifest matches the spec and the result's hash, so any launcher can resume any sweep.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from uavrl.agents import registry
from uavrl.agents.base import agent_seal
from uavrl.agents.env_view import EnvView
from uavrl.agents.tracks import is_planning, track_of
from uavrl.experiments.board import manifest as mf
from uavrl.experiments.board.references import metric_value, single_layout_sim, stats_metric

from uavrl.core.errors import ConfigError, UavrlError
from uavrl.core.io import atomic_write_text, fsync_dir, strict_json
from uavrl.core.loaders import parse_json, read_json, read_text
from uavrl.engine.batched import training_batches
from uavrl.tasks.registry import StandardSplit, TaskSpec, get_task

NON_LEARNING = {"mec_hover", "random_walk", "greedy"}
"""Agents that learn nothing: one training episode (an agent class may also say ``learns = False``)."""
LAYOUT_BOUND = {"tabular"}
"""Agents whose state is tied to one deployment (cannot run ``per-episode`` tasks); an agent
class may also say ``layout_bound = True``."""
UNITS = ("episodes", "uav_steps")
RESULT_FILE = "result.json"
MANIFEST_FILE = "manifest.json"
COMPACT = (",", ":")
"""A run's files are compact JSON (one line each): small enough to commit the runs behind a page."""
ABSOLUTE_FACTOR = 10
"""The best point is evaluated again with this many times the task's evaluation episodes."""
FAULT_ENV = "UAVRL_TEST_FAULT"
"""Test-only fault injection (as in :mod:`uavrl.experiments.runner`): ``board-kill:<dir>`` (the run
whose directory ends with ``<dir>`` SIGKILLs its process with its files in its staging folder,
before the rename), ``board-stall:<dir>`` (it sleeps there for a minute), ``board-kill-page:<file>``
(the leaderboard SIGKILLs itself once it has written the report's ``<file>``, before the rest)."""


def learns(name: str) -> bool:
    """Whether agent ``name`` learns (non-learners train one episode)."""
    return name not in NON_LEARNING and getattr(registry.get(name), "learns", True)


def layout_bound(name: str) -> bool:
    """Whether agent ``name``'s state is tied to one deployment."""
    return name in LAYOUT_BOUND or bool(getattr(registry.get(name), "layout_bound", False))


@dataclass(frozen=True)
class BoardRun:
    """The spec of one leaderboard run (everything its result depends on).

    Attributes:
        task: the task id (``name-vN``); task_hash: its spec hash (a changed task is another run).
        agent: the registry name; label: the row it is shown in (an agent with parameters).
        params: hyperparameters passed to the agent (the agent's defaults fill the rest).
        seed: the agent's seed (also the seed of the UAVs' fixed start).
        layout: the evaluation layout trained on (``per-layout``), None for ``per-episode``.
        eval_layouts: the layouts evaluated on.
        unit: ``"episodes"`` or ``"uav_steps"``; budget: the points, ascending.
        eval_episodes: greedy evaluation episodes per layout at every point.
        absolute_factor: the best point's re-evaluation uses this many times ``eval_episodes``.
        train_pool: the standard track (:func:`uavrl.tasks.registry.standard_split`): train on
            these layouts (a new one every episode) and evaluate on ``eval_layouts``, which are
            held out; empty: the task's own protocol.
        fresh: the standard track's fresh split: after the last point, evaluate on this many
            layouts drawn at run time (the seed is drawn where the evaluation runs and recorded
            in the result); 0: none.
    """

    task: str
    task_hash: str
    agent: str
    label: str
    seed: int
    layout: int | None
    eval_layouts: tuple[int, ...]
    unit: str
    budget: tuple[int, ...]
    eval_episodes: int
    absolute_factor: int = ABSOLUTE_FACTOR
    params: dict[str, Any] = field(default_factory=dict)
    train_pool: tuple[int, ...] = ()
    fresh: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready data (tuples as lists; the standard track's fields only when
        set, so the key of a spec of the task's own protocol does not change)."""
        d = asdict(self)
        d["eval_layouts"], d["budget"] = list(self.eval_layouts), list(self.budget)
        d["train_pool"] = list(self.train_pool)
        for name in ("train_pool", "fresh"):
            if not d[name]:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BoardRun:
        """The spec :meth:`to_dict` wrote."""
        fields = {**d, "eval_layouts": tuple(d["eval_layouts"]), "budget": tuple(d["budget"])}
        fields["train_pool"] = tuple(d.get("train_pool", ()))
        return cls(**fields)

    def __hash__(self) -> int:
        return hash(self.key())

    def key(self) -> str:
        """16 hex digits of SHA-256 over the spec."""
        return mf.digest(mf.canonical(self.to_dict()))[:16]

    def directory(self, root: Path) -> Path:
        """``<root>/<task>/<label>/layout<L>-seed<s>`` (``seed<s>`` for per-episode runs)."""
        name = f"layout{self.layout}-seed{self.seed}" if self.layout is not None else f"seed{self.seed}"
        return Path(root) / self.task / self.label / name


def finished(spec: BoardRun, root: Path) -> dict[str, Any] | None:
    """The result of ``spec`` if its directory holds it: a manifest naming this very spec and
    the SHA-256 of the ``result.json`` beside it; None otherwise (the run is done again)."""
    run_dir = spec.directory(root)
    try:
        meta = read_json(run_dir / MANIFEST_FILE, "run manifest", dict)
        text = read_text(run_dir / RESULT_FILE, "run result")
        if meta.get("spec") != spec.to_dict() or meta.get("result_sha256") != mf.digest(text):
            return None
        result = parse_json(text, run_dir / RESULT_FILE, "run result", dict)
    except (OSError, ValueError, UavrlError):
        return None
    return result


def read_manifest(spec: BoardRun, root: Path) -> dict[str, Any]:
    """The manifest of a finished run ({} when unreadable)."""
    try:
        return read_json(spec.directory(root) / MANIFEST_FILE, "run manifest", dict)
    except (OSError, ValueError, UavrlError):
        return {}


def _one_torch_thread() -> None:
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a core dependency
        return
    torch.set_num_threads(1)


def execute(spec: BoardRun, root: Path, resume: bool = True) -> dict[str, Any]:
    """Do the run of ``spec`` under ``root`` (read back when finished and ``resume``); returns
    its result. A learner that refuses the task (a ConfigError while it is built or trained, e.g.
    a batch smaller than the task's training pool) ends the run with ``{"failed": reason}``, a
    finished run like any other, so the page's cell says why instead of the sweep stopping."""
    if resume:
        done = finished(spec, root)
        if done is not None:
            return done
    _one_torch_thread()
    load_start = mf.load_average()
    t0 = time.perf_counter()
    task = get_task(spec.task)
    if task.spec_hash() != spec.task_hash:
        raise ConfigError(f"task {spec.task} hash", spec.task_hash, f"{task.spec_hash()} (this code's)")
    try:
        result, resolved = _train_and_evaluate(spec, task)
    except ConfigError as exc:
        if not learns(spec.agent):
            raise
        result, resolved = {"spec_key": spec.key(), "failed": " ".join(str(exc).split())}, dict(spec.params)
    text = strict_json(result, sort_keys=True, separators=COMPACT)
    seeds = {"agent": spec.seed, "uav_start": spec.seed, "eval": _eval_seeds(spec.eval_episodes)}
    meta = mf.make_manifest(
        spec.to_dict(), spec.key(), resolved, text, seeds, time.perf_counter() - t0, load_start
    )
    _commit(spec.directory(root), text, strict_json(meta, sort_keys=True, default=str, separators=COMPACT))
    return json.loads(text)


def _commit(run_dir: Path, result_text: str, manifest_text: str) -> None:
    """Write both files into a staging folder of this process and rename it to ``run_dir`` (an
    older directory there is replaced; one another process finished first is kept)."""
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = run_dir.parent / f".{run_dir.name}.partial-{os.getpid()}"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    atomic_write_text(staging / RESULT_FILE, result_text)
    atomic_write_text(staging / MANIFEST_FILE, manifest_text)  # last: the run's end
    _fault(run_dir)
    old = None
    if run_dir.exists():  # moved aside, deleted once the new run is in place (clear_partial)
        old = run_dir.parent / f".{run_dir.name}.old-{os.getpid()}"
        os.replace(run_dir, old)
    try:
        os.replace(staging, run_dir)
    except OSError:
        if not run_dir.is_dir():
            raise
        shutil.rmtree(staging, ignore_errors=True)  # another process committed this run first
    fsync_dir(run_dir.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _fault(run_dir: Path) -> None:
    """The test-only fault hook (see :data:`FAULT_ENV`)."""
    point, _, where = os.environ.get(FAULT_ENV, "").partition(":")
    if not where or not run_dir.as_posix().endswith(where):
        return
    if point == "board-kill":
        import signal

        os.kill(os.getpid(), signal.SIGKILL)
    if point == "board-stall":
        time.sleep(60)


def page_fault(written: Path) -> None:
    """The test-only fault hook of the report (see :data:`FAULT_ENV`): called after each file."""
    point, _, where = os.environ.get(FAULT_ENV, "").partition(":")
    if point == "board-kill-page" and where and Path(written).as_posix().endswith(where):
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


def clear_partial(root: Path) -> int:
    """Remove the staging folders killed runs left under ``root``; the number removed (call it
    only while no run of the sweep is going).

    A run killed between :func:`_commit`'s two renames left no run directory: the run it was
    replacing moved aside (``.old-PID``) and its complete new run in the staging folder (its
    manifest written last). The new run is renamed into place, or else the older one restored;
    before, both were deleted and a finished run was lost (a run is read back only when its
    manifest's hash checks, :func:`finished`)."""
    for old in sorted(Path(root).glob("*/*/.*.old-*")):
        name, _, pid = old.name[1:].rpartition(".old-")
        target, staged = old.parent / name, old.parent / f".{name}.partial-{pid}"
        if target.exists():
            continue
        complete = (staged / MANIFEST_FILE).is_file() and (staged / RESULT_FILE).is_file()
        try:
            os.replace(staged if complete else old, target)
        except OSError:
            continue  # left where it is, never deleted in place of the run
        fsync_dir(old.parent)
    removed = 0
    for p in Path(root).glob("*/*/.*.partial-*"):
        shutil.rmtree(p, ignore_errors=True)
        removed += 1
    for p in Path(root).glob("*/*/.*.old-*"):
        shutil.rmtree(p, ignore_errors=True)
    return removed


def _eval_seeds(episodes: int) -> list[int]:
    from uavrl.experiments.runner import eval_seed

    return [eval_seed(k) for k in range(episodes)]


def _train_and_evaluate(
    spec: BoardRun, task: TaskSpec, stop_after: int | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run of ``spec`` (its result and the agent's resolved parameters); ``stop_after``: end
    after that many budget points, without the fresh split (:mod:`.reproduce`'s check of a stored
    run: every step up to there is the full run's)."""
    from uavrl.engine.simulator import Simulator
    from uavrl.tasks.layouts import LayoutPerEpisode

    if spec.layout is not None:
        build: Any = functools.partial(single_layout_sim, task, spec.layout, spec.seed)
    else:
        pool = spec.train_pool or task.train_layouts
        build = functools.partial(LayoutPerEpisode, task.config(spec.seed), pool)
    # the training world: a planning-track agent is handed it; a learning-track agent gets the env
    # view of it (uavrl.agents.env_view), built inside the view, its code sealed
    model, train_sim = registry.make_for_training(spec.agent, build, dict(spec.params), spec.seed)
    del build
    # the evaluation worlds: in this process for the planning track only; a learning-track agent's
    # are played in a worker process (uavrl.experiments.eval_worker), so its process never holds them
    eval_sims: dict[int, Any] = {}
    if is_planning(model) and spec.layout is not None:
        eval_sims = {
            spec.layout: Simulator(
                scenario=train_sim.scenario, deployment=train_sim.deployment, record_trajectory=False
            )
        }
    elif is_planning(model):
        eval_sims = {L: single_layout_sim(task, L, spec.seed) for L in spec.eval_layouts}
    isolated = _Isolated(
        task, spec.seed, [spec.layout] if spec.layout is not None else list(spec.eval_layouts)
    )
    try:
        return _points(spec, task, model, train_sim, eval_sims, isolated, stop_after)
    finally:
        isolated.close()


def _points(
    spec: BoardRun,
    task: TaskSpec,
    model: Any,
    train_sim: Any,
    eval_sims: dict[int, Any],
    isolated: _Isolated,
    stop_after: int | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Train to every budget point, evaluate there (and the best point again), then the fresh split."""
    battery = task.config().uav.battery_steps
    per_episode = max(1, train_sim.n_uavs) * battery
    last = spec.budget[-1]
    with agent_seal(model):
        model.plan(last if spec.unit == "episodes" else max(1, math.ceil(last / per_episode)))
    count = {"episodes": 0, "joint_steps": 0, "uav_steps": 0}
    seen: set[int] = set()

    def on_episode(record: Any) -> None:
        count["episodes"] += 1
        count["joint_steps"] += int(record.steps)
        count["uav_steps"] += int(record.steps) * int(train_sim.n_uavs)
        if spec.layout is None:
            seen.add(int(train_sim.layout))

    points: list[dict[str, Any]] = []
    best: tuple[float, int] | None = None
    absolute: dict[str, Any] = {}
    for point in spec.budget[:stop_after]:
        _learn_to(model, spec.unit, point, count, on_episode, per_episode)
        layouts = _evaluate(model, task, eval_sims, spec.eval_episodes, isolated)
        points.append({"budget": point, **count, "layouts": layouts})
        mean = _mean_metric(layouts)
        if best is None or mean > best[0]:
            best = (mean, len(points) - 1)
            absolute = {
                "point": len(points) - 1,
                "budget": point,
                **count,
                "layouts": _evaluate(
                    model, task, eval_sims, spec.eval_episodes * spec.absolute_factor, isolated
                ),
            }
    batches = _training_batches(train_sim)
    if batches:  # the batch copies' episodes were what trained, not the lone view's
        seen = {int(L) for b in batches for L in b["played"]}
    held_out = set(task.eval_layouts) | set(spec.eval_layouts)
    if seen & held_out:  # pragma: no cover - the pool is the training split
        raise RuntimeError(f"{task.id}: training saw evaluation layouts {sorted(seen & held_out)}")
    result = {
        "spec_key": spec.key(),
        "n_uavs": {str(L): int(s.n_uavs) for L, s in eval_sims.items()} or dict(isolated.n_uavs),
        "track": track_of(model).value,
        "points": points,
        "absolute": absolute,
        "train_layouts_seen": sorted(seen),
    }
    if spec.layout is None:  # where train_layouts_seen came from (runs before this lack it)
        result["train_layouts_from"] = "batch copies" if batches else "lone view"
        result["train_batches"] = [{"copies": b["copies"], "layouts": b["layouts"]} for b in batches]
    if spec.fresh and stop_after is None:
        result["fresh"] = _fresh(model, task, spec, isolated)
    return result, _resolved(model, spec)


def _training_batches(train_sim: Any) -> list[dict[str, Any]]:
    """The batches built for training from ``train_sim`` (an env view or, on the planning track,
    the simulator) and the layouts their copies played."""
    return train_sim.training_batches() if isinstance(train_sim, EnvView) else training_batches(train_sim)


def _fresh(model: Any, task: TaskSpec, spec: BoardRun, isolated: _Isolated) -> dict[str, Any]:
    """The trained agent on ``spec.fresh`` layouts drawn at run time (none of the task's training
    or published evaluation layouts, nor the spec's; the UAV count of the spec's evaluation
    layouts): the split's seed, each layout's metric per episode and its hover metric (score 0).

    A learning-track agent is evaluated by the worker, which draws the split's seed itself (the
    agent's process learns it with the results); a planning-track agent, handed the simulator
    anyway, in this process from a seed of the OS.
    """
    import secrets

    from uavrl.experiments.board.references import hover_coverage
    from uavrl.experiments.eval_worker import FreshSplit, draw_fresh_layouts

    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    exclude = tuple(sorted({*task.train_layouts, *task.eval_layouts, *spec.eval_layouts, *spec.train_pool}))
    n_uavs = int(next(iter(isolated.n_uavs.values()), 0)) if isolated.n_uavs else 0
    if not n_uavs:
        n_uavs = int(single_layout_sim(task, spec.eval_layouts[0], spec.seed).n_uavs)
    split = FreshSplit(int(spec.fresh), exclude, n_uavs)
    cfg = task.config(spec.seed)
    if not is_planning(model):
        from uavrl.experiments.eval_worker import evaluate_isolated

        got = evaluate_isolated(
            model, cfg, split, spec.eval_episodes, _eval_seeds(spec.eval_episodes), isolated.worker()
        )
        layouts, split_seed = [int(x) for x in got.layouts], int(got.split_seed)
        values = {
            str(L): [metric_value(task, _row(r), len(recs[0].uav_rewards)) for r in recs]
            for L, recs in zip(layouts, got.records)
        }
    else:
        split_seed = secrets.randbits(63)
        layouts = draw_fresh_layouts(cfg, split, split_seed)
        sims = {L: Simulator(scenario=make_scenario(cfg, L), record_trajectory=False) for L in layouts}
        values = _evaluate(model, task, sims, spec.eval_episodes)
    return {
        "split_seed": split_seed,
        "layouts": values,
        "hover": {str(L): hover_coverage(task, L, spec.seed) for L in layouts},
    }


def _row(r: Any) -> dict[str, Any]:
    return {
        "coverage_final": r.coverage_final,
        "coverage_best": r.coverage_best,
        "system_reward": r.system_reward,
        "steps": r.steps,
    }


def _learn_to(
    model: Any, unit: str, point: int, count: dict[str, int], on_episode: Callable, per_episode: int
) -> None:
    """Train until ``count[unit]`` reaches ``point`` (the agent may stop earlier)."""
    while count[unit] < point:
        before = count["episodes"]
        more = point - count[unit] if unit == "episodes" else math.ceil((point - count[unit]) / per_episode)
        model.learn(before + max(1, more), on_episode)
        if count["episodes"] == before:  # the agent stopped
            return


@dataclass
class _Isolated:
    """A learning-track agent's evaluation layouts, played by the evaluation worker: one worker
    for every evaluation of the run (started at the first, ended by :meth:`close`)."""

    task: TaskSpec
    seed: int
    layouts: list[int]
    n_uavs: dict[str, int] = field(default_factory=dict)
    _worker: Any = None

    def worker(self) -> Any:
        """The run's evaluation worker (:class:`uavrl.experiments.eval_worker.EvalWorker`)."""
        if self._worker is None:
            from uavrl.experiments.eval_worker import EvalWorker

            self._worker = EvalWorker()
        return self._worker

    def close(self) -> None:
        """End the worker, if one was started."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def evaluate(self, model: Any, episodes: int) -> dict[str, list[float]]:
        from uavrl.experiments.eval_worker import evaluate_isolated

        result = evaluate_isolated(
            model, self.task.config(self.seed), self.layouts, episodes, _eval_seeds(episodes), self.worker()
        )
        out = {}
        for layout, recs in zip(result.layouts, result.records):
            n = len(recs[0].uav_rewards)
            self.n_uavs[str(layout)] = n
            out[str(layout)] = [metric_value(self.task, _row(r), n) for r in recs]
        return out


def _evaluate(
    model: Any, task: TaskSpec, sims: dict[int, Any], episodes: int, isolated: _Isolated | None = None
) -> dict[str, list[float]]:
    """Per layout, the task's metric of each greedy evaluation episode (seeds ``eval_seed(k)``):
    in this process for a planning-track agent, by the evaluation worker for a learning-track one."""
    from uavrl.agents.base import run_episode

    if not is_planning(model) and isolated is not None:
        return isolated.evaluate(model, episodes)
    out = {}
    for layout, sim in sims.items():
        values = []
        for seed in _eval_seeds(episodes):
            run_episode(model, sim, seed=seed)
            values.append(stats_metric(task, sim.stats, sim.n_uavs))
        out[str(layout)] = values
    return out


def _mean_metric(layouts: dict[str, list[float]]) -> float:
    values = [v for vs in layouts.values() for v in vs]
    return sum(values) / len(values) if values else float("-inf")


def _resolved(model: Any, spec: BoardRun) -> dict[str, Any]:
    """The agent's full parameters after its defaults were merged (JSON-ready)."""
    params = getattr(model, "params", None)
    if not isinstance(params, dict):
        params = dict(spec.params)
    return json.loads(json.dumps(params, default=repr))


def cell_runs(
    task: TaskSpec,
    agent: str,
    eval_layouts: Sequence[int],
    unit: str,
    budget: Sequence[int],
    params: dict[str, Any] | None = None,
    label: str | None = None,
    split: StandardSplit | None = None,
    fresh: int = 0,
) -> list[BoardRun]:
    """The runs of one cell: per seed of the task, and per layout on ``per-layout`` tasks;
    non-learning agents get one training episode whatever the budget.

    With ``split`` (the standard track): one run per seed of the split, trained on its pool and
    evaluated on ``eval_layouts`` (held out: the split's), and on ``fresh`` fresh layouts."""
    if unit not in UNITS:
        raise ConfigError("budget unit", unit, " or ".join(UNITS))
    if not learns(agent):
        unit, budget = "episodes", (1,)
    if not budget or any(int(b) < 1 for b in budget) or list(budget) != sorted(set(budget)):
        raise ConfigError("budget", list(budget), "distinct ascending integers >= 1")
    if split is not None:
        if set(eval_layouts) & set(split.train_pool):
            raise ConfigError("standard split", list(eval_layouts), "layouts outside the training pool")
        return [
            BoardRun(
                task=task.id,
                task_hash=task.spec_hash(),
                agent=agent,
                label=label or agent,
                seed=int(seed),
                layout=None,
                eval_layouts=tuple(int(x) for x in eval_layouts),
                unit=unit,
                budget=tuple(int(b) for b in budget),
                eval_episodes=task.eval_episodes,
                params=dict(params or {}),
                train_pool=tuple(int(x) for x in split.train_pool),
                fresh=int(fresh),
            )
            for seed in dict.fromkeys(split.seeds)
        ]
    layouts = [[L] for L in eval_layouts] if task.protocol == "per-layout" else [list(eval_layouts)]
    return [
        BoardRun(
            task=task.id,
            task_hash=task.spec_hash(),
            agent=agent,
            label=label or agent,
            seed=int(seed),
            layout=chosen[0] if task.protocol == "per-layout" else None,
            eval_layouts=tuple(int(x) for x in chosen),
            unit=unit,
            budget=tuple(int(b) for b in budget),
            eval_episodes=task.eval_episodes,
            params=dict(params or {}),
        )
        for seed in dict.fromkeys(task.seeds)
        for chosen in layouts
    ]
