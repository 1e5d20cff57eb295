"""``uavrl tune``: hyperparameter search with Optuna, on a task's training layouts only.

A study is one (agent, task) pair. Every trial samples hyperparameters from the agent's search
space (:data:`SEARCH_SPACES`, TPE sampler seeded by ``--sampler-seed``), trains the agent for
``--episodes`` episodes on each training layout x seed, and scores the mean greedy evaluation
coverage over them (evaluation episodes on the same training layouts: the held-out layouts are
never seen while tuning). A ``per-episode`` task (a new layout every episode, scored on layouts
never trained on) is tuned the way it is scored: one run per seed on the pool of its training
layouts less a few validation layouts (``--layouts``; default the pool's last
:data:`VALIDATION_LAYOUTS`), scored on those; its held-out layouts stay unseen. Training runs in
``--rungs`` chunks; after each chunk the trial reports its mean coverage so far and the median
pruner may stop it.

The study lives in its directory: ``study.db`` (SQLite; ``--storage`` takes any Optuna storage
URL, e.g. a shared database, or ``journal:<file>`` for a journal file that several workers on
one file system share), ``trials.csv`` (every trial, rewritten after each), ``command.txt``
(every command that worked on it) and ``best.yaml`` (the best trial's full parameters). Running
the same command again resumes the study until it holds ``--trials`` finished trials.
``--ship FILE`` writes the best parameters as an agent config with a header stating the budget and a
``variant`` block, so that the file put in ``agents/configs/`` is a named configuration of the agent.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import os
import re
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from uavrl.experiments.tune_report import (  # noqa: F401  (the study's records, importable from here)
    rung_stops,
    shipped_variant,
    study_header,
    study_page,
    trials_csv,
)
from uavrl.experiments.tune_spaces import (  # noqa: F401  (the search spaces, importable from here)
    SEARCH_SPACES,
    FirstTrial,
    Sampler,
    search_space,
)

from uavrl.core.errors import ConfigError, FileError, UavrlError
from uavrl.core.io import (
    append_line,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    readable_log,
)

MAX_SEED = 2**32 - 1
"""The largest run seed (numpy's and torch's generators take 32 bits)."""


def tuned_agent(text: str, agent_params: list[tuple[str, str, Any]]) -> tuple[Any, dict[str, Any]]:
    """``--agent NAME[@FILE]`` and ``--agent-param``: the agent's entry and the hyperparameters every
    trial gets besides the searched ones (the file's, then the flags'), checked by the agent's
    declared checks. A searched key is refused: the study chooses it."""
    from uavrl.experiments.agent_params import check_schema, parse_agent

    entry = parse_agent(text, "--agent")
    sample = search_space(entry.name)
    params = dict(entry.params)
    for who, key, value in agent_params:
        if who not in (text, entry.name, entry.label):
            raise ConfigError("--agent-param", f"{who}.{key}", f"a parameter of the agent tuned, {text}")
        params[key] = value
    check_schema(entry.name, params)
    searched = sample(FirstTrial())
    clash = sorted(set(params) & set(searched))
    if clash:
        raise ConfigError(
            "--agent-param" if any(k == clash[0] for _, k, _ in agent_params) else "--agent",
            f"{entry.label}.{clash[0]}",
            f"a hyperparameter outside {entry.name}'s search space ({', '.join(sorted(searched))}): "
            "the study chooses those",
        )
    return entry, params


VALIDATION_LAYOUTS = 3
"""Validation layouts (the last of the training pool) a ``per-episode`` task is tuned on by default."""


def training_target(
    task: str | None, preset_name: str, layouts: list[int] | None, split: str = "task"
) -> tuple[str, Any, list[int], list[int] | None]:
    """(name, config of a run seed, UE layouts scored, training pool) of what is tuned on.

    ``task`` names a task of the registry (its training layouts; ``layouts`` may pick a subset of
    them); without one, ``preset_name`` on ``layouts`` (default ``[0]``). The pool is None but
    for a ``per-episode`` task: its training layouts less the scored (validation) ones, which are
    ``layouts`` or the last :data:`VALIDATION_LAYOUTS` of its training layouts. ``split="standard"``:
    any task is tuned the way the standard track trains it (:func:`uavrl.tasks.registry.held_out_split`:
    its training pool, a new layout every episode), on that pool less the validation layouts, scored
    on them; its evaluation layouts stay unseen.
    """
    if split != "task" and task is None:
        raise ConfigError("--split", split, "only with --task (a preset has no split)")
    if task is not None:
        from uavrl.tasks import registry as tasks

        spec = tasks.get_task(task)
        train = list(spec.train_layouts)
        per_episode = spec.protocol == "per-episode"
        if split == "standard":
            train = [int(k) for k in tasks.held_out_split(spec).train_pool]  # a study: any track
            per_episode = True
        if layouts is None:
            chosen = train[-VALIDATION_LAYOUTS:] if per_episode else train
        else:
            chosen = layouts
        bad = [k for k in chosen if k not in train]
        if bad:
            raise ConfigError("--layouts", bad, f"training layouts of task {task}: {train}")
        if not per_episode:
            return spec.id, spec.config, chosen, None
        pool = [k for k in train if k not in chosen]
        if not pool:
            raise ConfigError(
                "--layouts", chosen, f"validation layouts leaving a training pool of task {task}: {train}"
            )
        return spec.id, spec.config, chosen, pool
    from uavrl.experiments.spec import ScenarioSpec

    scenario = ScenarioSpec(name=preset_name, preset=preset_name)
    scenario.config(0)  # a bad preset fails here
    return preset_name, scenario.config, layouts or [0], None


def objective_factory(
    agent: str,
    config_of: Callable[[int], Any],
    layouts: list[int],
    seeds: list[int],
    episodes: int,
    eval_episodes: int,
    rungs: int,
    fixed: dict[str, Any],
    pool: list[int] | None = None,
) -> Callable[[Any], float]:
    """The trial function: mean greedy coverage over layouts x seeds after ``episodes``.

    With a ``pool`` (a ``per-episode`` task), one run per seed trains on the pool, a new layout
    every episode, and is scored on every one of ``layouts`` (validation layouts, never trained on).
    """
    import optuna
    from uavrl.agents import registry
    from uavrl.experiments.runner import evaluate

    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    sample = search_space(agent)
    stops = rung_stops(episodes, rungs)

    def objective(trial: Any) -> float:
        params = {**fixed, **sample(trial)}
        runs = []
        for seed in seeds if pool is not None else []:
            from uavrl.tasks.layouts import LayoutPerEpisode

            world = functools.partial(LayoutPerEpisode, config_of(seed), pool)
            learner = registry.make_barred(agent, world, params, seed)  # a learner: on its env view
            learner.plan(episodes)
            evs = [
                Simulator(scenario=make_scenario(config_of(seed), layout), record_trajectory=False)
                for layout in layouts
            ]
            runs.append((learner, evs))
        for layout in layouts if pool is None else []:
            for seed in seeds:
                scenario = make_scenario(config_of(seed), layout)
                ev = Simulator(scenario=scenario, record_trajectory=False)
                world = functools.partial(Simulator, scenario=scenario, record_trajectory=False)
                learner = registry.make_barred(agent, world, params, seed)  # a learner: on its env view
                learner.plan(episodes)
                runs.append((learner, [ev]))
        t0 = time.perf_counter()
        score = 0.0
        for rung, stop in enumerate(stops):
            scores = []
            for learner, evs in runs:
                learner.learn(stop)
                for ev in evs:
                    rows = evaluate(learner, ev, eval_episodes, stop)
                    scores.append(np.mean([r["coverage_final"] for r in rows]))
            score = float(np.mean(scores))
            trial.report(score, stop)
            trial.set_user_attr("wall_s", time.perf_counter() - t0)
            trial.set_user_attr("cpus", os.cpu_count())
            if rung < len(stops) - 1 and trial.should_prune():
                raise optuna.TrialPruned()
        return score

    return objective


def _storage(url: str | None, study_dir: Path) -> Any:
    import optuna

    if url is None:
        return f"sqlite:///{study_dir / 'study.db'}"
    if url.startswith("journal:"):
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        return JournalStorage(JournalFileBackend(url.removeprefix("journal:")))
    return optuna.storages.RDBStorage(url)


def check_build(agent: str, params: dict[str, Any], config: Any, layout: int) -> None:
    """Build ``agent`` once with ``params`` and the first point of its search space on ``layout``:
    what its own checks refuse only with a world (a cell finer than the task's grid) fails here."""
    from uavrl.agents import registry

    from uavrl.engine.simulator import Simulator
    from uavrl.world.scenario import make_scenario

    world = functools.partial(Simulator, scenario=make_scenario(config, layout), record_trajectory=False)
    registry.make_barred(agent, world, {**params, **search_space(agent)(FirstTrial())}, 0)


def fixed_params(agent: str) -> dict[str, Any]:
    """The parameters every trial of ``agent`` gets besides its search space: ``torch_threads=1``
    for agents that take it (trials run side by side), nothing for the others (cem_placement is
    numpy only and refuses a parameter it does not have)."""
    from uavrl.agents import registry

    defaults = getattr(registry.get(agent), "defaults", None) or {}
    return {"torch_threads": 1} if "torch_threads" in defaults else {}


TRIAL_LOCK = ".trials.lock"
"""The lock file in the study directory that every worker takes to count and start a trial."""


def _alive(worker: Any) -> bool:
    """Whether the ``host:pid`` a trial recorded is a live process of this machine (or of another)."""
    import socket

    host, _, pid = str(worker).rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return True  # another machine's: not ours to judge
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run_trials(
    study: Any,
    objective: Callable[[Any], float],
    study_dir: Path,
    trials: int,
    sampler_seed: int,
    startup_trials: int,
    timeout: float | None,
    callback: Callable[[Any, Any], None],
) -> int:
    """Run trials until the study holds ``trials`` finished, running or pruned ones, each started
    under an ``fcntl`` lock in ``study_dir`` (:data:`TRIAL_LOCK`): workers sharing the study count
    and start trials one at a time, so two workers with ``--trials 4`` run 4 trials in all, and
    each trial's sampler is seeded by the trials before it (no two workers draw the same start-up
    trial). A trial left RUNNING by a worker of this machine that died is marked failed (and run
    again). Returns how many trials this worker ran."""
    import fcntl
    import socket

    import optuna

    TrialState = optuna.trial.TrialState
    counted = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING, TrialState.WAITING)
    me = f"{socket.gethostname()}:{os.getpid()}"
    lock_path = study_dir / TRIAL_LOCK
    t0 = time.monotonic()
    ran = 0
    while timeout is None or time.monotonic() - t0 < timeout:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_NONBLOCK, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                if not _alive(t.user_attrs.get("worker")):
                    study._storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL)
            existing = study.get_trials(deepcopy=False)
            if sum(t.state in counted for t in existing) >= trials:
                break
            study.sampler = optuna.samplers.TPESampler(
                seed=(sampler_seed + len(existing)) % (MAX_SEED + 1), n_startup_trials=startup_trials
            )
            trial = study.ask()
            trial.set_user_attr("worker", me)
        finally:
            os.close(fd)
        try:
            value = objective(trial)
        except optuna.TrialPruned:
            frozen = study.tell(trial, state=TrialState.PRUNED)
        except BaseException:
            study.tell(trial, state=TrialState.FAIL)
            raise
        else:
            frozen = study.tell(trial, value)
        ran += 1
        callback(study, frozen)
    return ran


def _finished(study: Any) -> int:
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return sum(t.state in states for t in study.trials)


BUDGET_KEYS = (
    "agent",
    "target",
    "kind",
    "layouts",
    "pool",
    "seeds",
    "episodes",
    "eval_episodes",
    "rungs",
    "startup_trials",
    "sampler_seed",
)
"""What a study is: stored in it when created, refused when a resuming command asks for another."""

FLAG_OF = {"target": "--task", "kind": "--task", "pool": "--layouts"}
"""The flag that sets a budget key whose name is not a flag's."""


def study_budget(args: argparse.Namespace, target: str, layouts: list[int], pool: list[int] | None) -> dict:
    """The budget of a study run by ``args`` (JSON-able values only)."""
    return {
        "agent": args.agent,
        "target": target,
        "kind": ("the standard split of task" if getattr(args, "split", "task") == "standard" else "task")
        if args.task is not None
        else "preset",
        "layouts": [int(k) for k in layouts],
        "pool": None if pool is None else [int(k) for k in pool],
        "seeds": [int(k) for k in args.seeds],
        "episodes": int(args.episodes),
        "eval_episodes": int(args.eval_episodes),
        "rungs": int(args.rungs),
        "startup_trials": int(args.startup_trials),
        "sampler_seed": int(args.sampler_seed),
    }


def check_journal(path: Path) -> None:
    """A journal file's records before Optuna appends to it, under the journal's own lock.

    A writer killed mid-append leaves a last record without its line break; Optuna's next append
    would join it to the new record, and the journal could never be read again. That torn tail
    (a record that was never complete) is cut off, said in one line on stderr. A complete line
    that is not a JSON record (a damaged or foreign file) is a ConfigError naming its number."""
    import json

    from optuna.storages.journal import JournalFileSymlinkLock
    from optuna.storages.journal._file import get_lock_file

    if not path.is_file() or path.stat().st_size == 0:
        return
    with get_lock_file(JournalFileSymlinkLock(str(path))):
        raw = path.read_bytes()
        complete, _, torn = raw.rpartition(b"\n")
        lines = complete.split(b"\n") if complete else []
        for number, line in enumerate(lines, start=1):
            try:
                record = json.loads(line)
            except (UnicodeDecodeError, json.JSONDecodeError):
                record = None
            if not isinstance(record, dict) or "op_code" not in record:
                allowed = f"an Optuna journal (line {number} is not one of its records)"
                raise ConfigError("--storage", f"journal:{path}", allowed)
        if torn and not torn.startswith(b'{"op_code"'):  # not a record Optuna began: not ours to cut
            raise ConfigError(
                "--storage", f"journal:{path}", "an Optuna journal (its last line is not a record)"
            )
        if torn:
            with open(path, "r+b") as fh:
                fh.truncate(len(raw) - len(torn))
                os.fsync(fh.fileno())
            print(
                f"--storage journal:{path}: its last record was cut short (a writer stopped "
                f"mid-append): removed ({len(torn)} bytes); its {len(lines)} complete records kept",
                file=sys.stderr,
            )


def check_storage(url: str | None) -> None:
    """``--storage`` is absent (SQLite in the study directory), ``journal:<file>`` with a file that
    can be written, or a database URL SQLAlchemy can parse (one-line ConfigError otherwise)."""
    if url is None:
        return
    if url.startswith("journal:"):
        check_journal(check_output_file("--storage", url.removeprefix("journal:")))
        return
    try:
        from sqlalchemy.engine import make_url

        make_url(url)
    except Exception:  # noqa: BLE001 - SQLAlchemy's parse errors are of several kinds
        raise ConfigError(
            "--storage", mask_url(url), "a database URL (e.g. sqlite:///study.db) or journal:<file>"
        ) from None


def mask_url(text: str) -> str:
    """``text`` with the password of every URL in it masked (``user:***@host``): what is shown on
    stderr, in ``command.txt`` and in a shipped header."""
    return re.sub(r"(://[^:/@\s]*:)[^@\s]*@", r"\1***@", str(text))


def _recorded(command: list[str]) -> str:
    """The command as it can be run again (shell-quoted), passwords in storage URLs masked."""
    return shlex.join([mask_url(c) for c in command])


def run_tune(args: argparse.Namespace) -> int:
    """Create or resume the study, run trials until it holds ``--trials``, write its files.

    Every argument, path and the storage are checked before anything is written. A study stores
    its budget (:data:`BUDGET_KEYS`) when created; a resuming command that asks for another is
    refused, so every trial of a study, and the header of a shipped file, describe one budget.
    Each command draws its sampler seed from ``--sampler-seed`` and the number of trials already
    in the study, so a command resuming after another does not repeat its draws (workers that
    start together on a shared storage see the same count, and may draw the same start-up trials).
    """
    import optuna

    entry, user_params = tuned_agent(args.agent, list(getattr(args, "agent_param", None) or []))
    if args.task is not None and args.preset is not None:
        raise ConfigError("--preset", args.preset, "not given with --task (a task names its preset)")
    if args.timeout is not None and not (0 < args.timeout < math.inf):
        raise ConfigError("--timeout", args.timeout, "a number of seconds > 0")
    if args.rungs > args.episodes:
        raise ConfigError("--rungs", args.rungs, f"1..--episodes ({args.episodes})")
    for field, values in (("--layouts", args.layouts or []), ("--seeds", args.seeds)):
        if len(set(values)) != len(values):
            raise ConfigError(field, ",".join(map(str, values)), "distinct values")
    if max(args.seeds) > MAX_SEED:
        raise ConfigError("--seeds", max(args.seeds), f"0..{MAX_SEED}")
    if args.sampler_seed > MAX_SEED:
        raise ConfigError("--sampler-seed", args.sampler_seed, f"0..{MAX_SEED}")
    split = getattr(args, "split", "task")
    target, config_of, layouts, pool = training_target(args.task, args.preset or "paper", args.layouts, split)
    if user_params:  # the agent's own checks, on a world of the study, before anything is written
        check_build(
            entry.name, {**fixed_params(entry.name), **user_params}, config_of(args.seeds[0]), layouts[0]
        )
    study_dir = check_output_dir("--study-dir", args.study_dir)
    if args.ship is not None:
        check_output_file("--ship", args.ship)
    if getattr(args, "md", None) is not None:
        check_output_file("--md", args.md)
    check_storage(args.storage)
    readable_log(study_dir / "command.txt")  # refused here, not after the study is stored
    budget = study_budget(args, target, layouts, pool)
    budget["agent"], budget["params"] = entry.label, user_params  # ppo@FILE: the file's stem
    name = f"{entry.label}-{target}"
    new_dir = not study_dir.exists()
    study_dir.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        storage = _storage(args.storage, study_dir)
        others = [s.study_name for s in optuna.get_all_study_summaries(storage) if s.study_name != name]
    except Exception as exc:  # noqa: BLE001 - any storage's failure to open
        if new_dir:  # leave no empty study directory behind
            with contextlib.suppress(OSError):
                study_dir.rmdir()
        why = mask_url(" ".join(str(exc).split())) or type(exc).__name__
        raise ConfigError(
            "--storage",
            mask_url(args.storage or str(study_dir / "study.db")),
            f"a storage that opens ({why})",
        ) from None
    if others and args.storage is None:  # its files (trials.csv, best.yaml) are one study's
        raise ConfigError(
            "--study-dir", str(study_dir), f"a directory of one study ({name}); it holds {', '.join(others)}"
        )
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, direction="maximize")
    stored = study.user_attrs.get("budget")
    if stored is None and study.trials:
        raise ConfigError(
            "--study-dir",
            str(study_dir),
            f"a study that states its budget ({len(study.trials)} trials from before budgets were kept)",
        )
    if stored is not None and not (isinstance(stored, dict) and set(BUDGET_KEYS) <= set(stored)):
        raise FileError(
            "study",
            mask_url(args.storage or str(study_dir / "study.db")),
            f"a damaged budget ({type(stored).__name__})",
            "a study written by 'uavrl tune' (start a new one with another --study-dir)",
        )
    if stored is None:
        study.set_user_attr("budget", budget)
    else:
        if stored.get("params", {}) != user_params:  # a study from before parameters: none
            raise ConfigError(
                "--agent-param",
                user_params,
                f"this study's {stored.get('params', {})} (resume with its parameters)",
            )
        for key in BUDGET_KEYS:
            if stored.get(key) != budget[key]:
                raise ConfigError(
                    FLAG_OF.get(key, "--" + key.replace("_", "-")),
                    budget[key],
                    f"this study's {stored.get(key)} (resume with its budget)",
                )
    given = list(getattr(args, "argv", sys.argv[1:]))
    argv = given[given.index("tune") + 1 :] if "tune" in given else []
    append_line(study_dir / "command.txt", _recorded(["uavrl", "tune", *argv]))  # a kill keeps the old lines
    study.pruner = optuna.pruners.MedianPruner(n_startup_trials=args.startup_trials, n_warmup_steps=0)
    fixed = {**fixed_params(entry.name), **user_params}
    sample = search_space(entry.name)
    objective = objective_factory(
        entry.name,
        config_of,
        layouts,
        args.seeds,
        args.episodes,
        args.eval_episodes,
        args.rungs,
        fixed,
        pool,
    )

    def write_files(study: Any, _trial: Any = None) -> None:
        atomic_write_text(study_dir / "trials.csv", trials_csv(study))
        done = [t for t in study.trials if t.state.name == "COMPLETE"]
        if done:
            best = {**fixed, **sample(optuna.trial.FixedTrial(study.best_params))}
            atomic_write_text(study_dir / "best.yaml", yaml.safe_dump(best, sort_keys=False))

    t0 = time.perf_counter()
    try:
        return _run_and_ship(args, study, objective, study_dir, write_files, t0)
    except UavrlError:
        raise
    except (ValueError, TypeError, KeyError, OverflowError, AttributeError) as exc:  # a tampered study
        raise FileError(
            "study",
            mask_url(args.storage or str(study_dir / "study.db")),
            f"damaged ({type(exc).__name__}: {mask_url(' '.join(str(exc).split()))[:120]})",
            "a study written by 'uavrl tune' (start a new one with another --study-dir)",
        ) from None


def _run_and_ship(
    args: argparse.Namespace,
    study: Any,
    objective: Callable[[Any], float],
    study_dir: Path,
    write_files,
    t0: float,
) -> int:
    """Run the trials left, write the study's files, print the best trial, ship it if asked."""
    run_trials(
        study,
        objective,
        study_dir,
        args.trials,
        args.sampler_seed,
        args.startup_trials,
        args.timeout,
        write_files,
    )
    write_files(study)
    wall = time.perf_counter() - t0
    print(f"study {study.study_name}: {len(study.trials)} trials in {study_dir} ({wall:.0f} s this time)")
    done = [t for t in study.trials if t.state.name == "COMPLETE"]
    if not done:
        if args.ship is not None:
            raise ConfigError("--ship", str(args.ship), "a study with a finished trial (none has finished)")
        print("no trial finished yet")
        return 0
    print(f"best trial {study.best_trial.number}: coverage {study.best_value:.3f} with {study.best_params}")
    if args.ship:
        best = yaml.safe_load((study_dir / "best.yaml").read_text())
        commands = (study_dir / "command.txt").read_text().splitlines()
        budget = study.user_attrs["budget"]
        header = study_header(budget, study, commands, str(args.study_dir))
        block = yaml.safe_dump({"variant": shipped_variant(budget)}, sort_keys=False)
        atomic_write_text(args.ship, header + block + yaml.safe_dump(best, sort_keys=False))
        print(f"shipped {args.ship}")
    if getattr(args, "md", None) is not None:
        commands = (study_dir / "command.txt").read_text().splitlines()
        page = study_page(study.user_attrs["budget"], study, commands, str(args.study_dir))
        atomic_write_text(args.md, page)
        print(f"wrote {args.md}")
    return 0
