"""Hostile inputs to the study modules' entry points (``python -m uavrl.experiments.X``), by
category: every count flag given 0, a negative, NaN, infinity, a huge or non-numeric value; every
output path given a directory, a path below a file, a read-only folder, the same path twice;
every saved-policy file given empty, truncated or foreign bytes. Each is refused with exit 2 and
one line naming the flag, before anything trains or plans, and nothing in the folder changes."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
from refusals import snapshot

from uavrl.core.errors import run_module

BAD_COUNTS = ["0", "-1", "nan", "inf", "-inf", "1e999", str(10**30), "ten", "", "1.5"]


def refused_module(capsys, module: str, argv: list[str], *words: str, root: Path | None = None) -> str:
    """``python -m uavrl.experiments.MODULE ARGV`` in this process, through its entry point
    (:func:`run_module`): exit 2, one line on stderr holding ``words``, no traceback, ``root``
    unchanged."""
    main = importlib.import_module(f"uavrl.experiments.{module}").main
    capsys.readouterr()
    before = snapshot(root) if root is not None else None
    with pytest.raises(SystemExit) as stop:
        run_module(lambda: main(argv))
    err = capsys.readouterr().err
    assert stop.value.code == 2, (argv, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    if root is not None:
        assert snapshot(root) == before, argv
    return err


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if a study trains, plays or plans before refusing its input."""
    from uavrl.experiments import (
        bench_view,
        dynamic_probe,
        learner_results,
        observation_cost,
        placement_offsets,
        pool_ablation,
        time_to_score,
    )
    from uavrl.experiments.board import reproduce as board_reproduce

    def fail(*a, **k):
        pytest.fail("work started before the input was refused")

    monkeypatch.setattr(learner_results, "run_seed", fail)
    monkeypatch.setattr(dynamic_probe, "probe_layout", fail)
    monkeypatch.setattr(dynamic_probe, "train_simulator", fail)
    monkeypatch.setattr(placement_offsets, "reference", fail)
    monkeypatch.setattr(time_to_score, "time_to_score", fail)
    monkeypatch.setattr(observation_cost, "measure", fail)
    monkeypatch.setattr(bench_view, "per_call_us", fail)
    monkeypatch.setattr(pool_ablation, "run", fail)
    monkeypatch.setattr(board_reproduce, "reproduce", fail)


STUDIES = {
    # module: (argv with its required flags, {count flag: smallest allowed})
    "dynamic_probe": (
        ["--task", "mobile-v1"],
        {"--layouts": 1, "--seed": 0, "--episodes": 1, "--freeze": 1},
    ),
    "learner_results": (
        ["--task", "paper-voice-v1", "--agent", "ppo_batch"],
        {"--episodes": 1, "--eval-every": 1, "--layouts": 1},
    ),
    "placement_offsets": (["--task", "paper-voice-v1"], {"--layouts": 1}),
    "time_to_score": (["--layouts", "1002"], {"--episodes": 1, "--eval-every": 1, "--seed": 0}),
    "observation_cost": (["--task", "paper-voice-v1"], {"--envs": 1, "--steps": 1, "--rounds": 1}),
    "bench_view": ([], {"--rounds": 1, "--joint-steps": 1}),
    "pool_ablation": (
        ["--task", "paper-voice-v1"],
        {"--episodes": 1, "--eval-every": 1, "--validation": 1, "--seed": 0},
    ),
    "board.reproduce": (["--out", "lb", "--runs", "x/y"], {"--points": 1}),
}
OUT_FLAG = {
    "dynamic_probe": True,
    "learner_results": True,
    "placement_offsets": False,
    "time_to_score": True,
    "observation_cost": False,
    "bench_view": False,
    "pool_ablation": True,
    "board.reproduce": False,
}

COUNT_CASES = [
    (module, flag, value)
    for module, (_, flags) in STUDIES.items()
    for flag, low in flags.items()
    for value in BAD_COUNTS
    if not (value == "0" and low == 0)
]


@pytest.mark.parametrize(("module", "flag", "value"), COUNT_CASES)
def test_every_study_count_flag_refuses_every_bad_number(tmp_path, capsys, no_work, module, flag, value):
    argv, _ = STUDIES[module]
    (tmp_path / "kept.json").write_text("{}")
    out = ["--out", str(tmp_path / "kept.json")] if OUT_FLAG[module] else []
    refused_module(capsys, module, [*argv, *out, flag, value], flag, root=tmp_path)


def _places(tmp: Path) -> dict[str, Path]:
    (tmp / "a folder").mkdir()
    (tmp / "a file").write_text("x")
    ro = tmp / "read only"
    ro.mkdir()
    ro.chmod(0o555)
    return {
        "a directory": tmp / "a folder",
        "below a file": tmp / "a file" / "x.json",
        "a read-only folder": ro / "x.json",
    }


OUTPUT_CASES = [
    (module, flag)
    for module in ("dynamic_probe", "learner_results", "time_to_score")
    for flag in ("--out", "--md")
]


@pytest.mark.parametrize(("module", "flag"), OUTPUT_CASES)
@pytest.mark.parametrize("kind", ["a directory", "below a file", "a read-only folder", "the other output"])
def test_every_study_output_is_checked_before_anything_runs(tmp_path, capsys, no_work, module, flag, kind):
    """A report path that cannot be written fails at once, not after hours of training."""
    argv, _ = STUDIES[module]
    places = _places(tmp_path)
    good = tmp_path / "good.json"
    if kind == "the other output":
        outputs = ["--out", str(good), "--md", str(good)]
        flag = "--md"
    else:
        other = "--md" if flag == "--out" else "--out"
        outputs = [flag, str(places[kind]), other, str(tmp_path / "other.md")]
    refused_module(capsys, module, [*argv, *outputs], flag, root=tmp_path)


@pytest.mark.parametrize(
    "shift", ["", "x", "nan", "inf", "-inf", "-0.1", "0", "1.5", "0.2,,0.4", "0.2,0.2", "2"]
)
def test_dynamic_probe_refuses_every_bad_shift(tmp_path, capsys, no_work, shift):
    argv = ["--task", "mobile-v1", "--out", str(tmp_path / "o.json"), f"--shift={shift}"]
    refused_module(capsys, "dynamic_probe", argv, "--shift", "(0, 1]", root=tmp_path)


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["-p", "learning_rate=1"], ["--param", "--agent"]),  # an override of no learner
        (["--agent", "ppo_batch", "-p", "learning_rate"], ["--param", "KEY=VALUE"]),
        (["--agent", "ppo_batch", "-p", "=1"], ["--param"]),
        (["--agent", "ppo_batch", "-p", "no_such_key=1"], ["no_such_key"]),
        (["--agent", "ppo_batch", "-p", "learning_rate=-1"], ["learning_rate"]),
        (["--agent", "ppo_batch", "-p", "learning_rate=NaN"], ["learning_rate"]),
        (["--agent", "no_such_agent"], ["no_such_agent"]),
        (["--layouts", "100000"], ["--layouts", "training pool"]),
    ],
)
def test_dynamic_probe_refuses_bad_agent_input_before_training(tmp_path, capsys, no_work, extra, words):
    argv = ["--task", "mobile-v1", "--out", str(tmp_path / "o.json"), *extra]
    refused_module(capsys, "dynamic_probe", argv, *words, root=tmp_path)


@pytest.mark.parametrize("kind", ["a directory", "below a file", "a read-only folder"])
def test_pool_ablation_checks_its_out_before_training(tmp_path, capsys, no_work, kind):
    argv = ["--task", "paper-voice-v1", "--out", str(_places(tmp_path)[kind])]
    refused_module(capsys, "pool_ablation", argv, "--out", root=tmp_path)


@pytest.mark.parametrize("runs", ["", ",", "a/b,a/b"])
def test_board_reproduce_refuses_an_empty_or_repeated_run_list(tmp_path, capsys, no_work, runs):
    argv = ["--out", str(tmp_path), f"--runs={runs}"]
    refused_module(capsys, "board.reproduce", argv, "--runs", root=tmp_path)


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["-p", "learning_rate"], ["--param", "KEY=VALUE"]),
        (["-p", "no_such_key=1"], ["no_such_key"]),
        (["-p", "learning_rate=-1"], ["learning_rate"]),
        (["--seeds", "0,0"], ["--seeds", "each once"]),
        (["--seeds", "-1"], ["--seeds"]),
        (["--seeds", str(2**40)], ["--seeds"]),
        (["--layout-ids", "1002,1002"], ["--layout-ids", "each once"]),
    ],
)
def test_learner_results_refuses_bad_input_before_training(tmp_path, capsys, no_work, extra, words):
    argv = ["--task", "paper-voice-v1", "--agent", "ppo_batch", "--out", str(tmp_path / "o.json"), *extra]
    refused_module(capsys, "learner_results", argv, *words, root=tmp_path)


@pytest.fixture(scope="module")
def saved_policy(tmp_path_factory) -> Path:
    """A ppo_batch policy file as its save writes it (untrained: the format is what counts)."""
    from uavrl.agents import registry
    from uavrl.experiments.board.references import single_layout_sim

    from uavrl.tasks.registry import get_task, standard_split

    task = get_task("paper-voice-v1")
    sim = single_layout_sim(task, standard_split(task).eval_layouts[0], 0)
    path = tmp_path_factory.mktemp("policy") / "agent.pt"
    registry.make_direct("ppo_batch", sim, {}, 0).save(path)
    return path


def _policy_files(tmp: Path, good: Path) -> dict[str, Path]:
    data = good.read_bytes()
    files = {
        "empty": b"",
        "text": b"not a policy\n",
        "truncated": data[: len(data) // 2],
        "one byte short": data[:-1],
        "a JSON file": b'{"actor": 1}',
    }
    out = {}
    for name, raw in files.items():
        out[name] = tmp / f"{name}.pt"
        out[name].write_bytes(raw)
    return out


@pytest.mark.parametrize("kind", ["empty", "text", "truncated", "one byte short", "a JSON file"])
def test_placement_offsets_refuses_a_damaged_policy_file_before_planning(
    tmp_path, capsys, no_work, saved_policy, kind
):
    path = _policy_files(tmp_path, saved_policy)[kind]
    argv = ["--task", "paper-voice-v1", "--layouts", "1", "--policy", "ppo_batch", "--policy-file", str(path)]
    refused_module(capsys, "placement_offsets", argv, "agent file", root=tmp_path)


def test_placement_offsets_refuses_another_agents_policy_file(tmp_path, capsys, no_work, saved_policy):
    argv = [
        "--task",
        "paper-voice-v1",
        "--layouts",
        "1",
        "--policy",
        "dqn",
        "--policy-file",
        str(saved_policy),
    ]
    refused_module(capsys, "placement_offsets", argv, "agent file")


@pytest.mark.parametrize("kind", ["empty", "text", "truncated", "a JSON file"])
def test_a_damaged_batched_checkpoint_is_one_line(tmp_path, saved_policy, kind):
    """read_checkpoint of a torn state.pt or counters.json: a FileError, not torch's message."""
    from uavrl.agents.torch_files import read_checkpoint, write_checkpoint

    from uavrl.core.errors import FileError

    folder = tmp_path / "ck"
    write_checkpoint(folder, {"x": __import__("torch").zeros(2)}, {"meta": {"a": 1}})
    raw = _policy_files(tmp_path, saved_policy)[kind].read_bytes()
    target = folder / ("counters.json" if kind == "text" else "state.pt")
    target.write_bytes(raw)
    with pytest.raises(FileError) as err:
        read_checkpoint(folder, {"a": 1}, "a test checkpoint")
    assert "\n" not in str(err.value) and str(target.name) in str(err.value)


DAMAGED_FILES = {
    "merge conflict": lambda text: f"<<<<<<< HEAD\n{text}\n=======\n{text}\n>>>>>>> other\n",
    "cut short": lambda text: text[: len(text) // 2],
    "a list": lambda text: f"[{text}]",
    "NaN": lambda text: text.replace("0.5", "NaN", 1),
    "not UTF-8": lambda text: text + "\udcff",
}


def _cache_writers(tmp: Path):
    """(path, the text of a file it reads, a merged write of a new entry) per writer."""
    import json

    from test_plan_cache import STATIC, STATIC_KEY
    from uavrl.experiments import plan_cache
    from uavrl.experiments.board import incumbents

    docs = tmp / "docs"
    (docs / "leaderboard").mkdir(parents=True)
    other = STATIC_KEY[:-1] + "9"
    return {
        "references.json": (
            docs / "leaderboard" / "references.json",
            json.dumps({STATIC_KEY: {**STATIC, "planner": 0.5}}, indent=1),
            lambda: plan_cache.save_cache(docs / "leaderboard" / "references.json", {other: STATIC}),
        ),
        "floors": (
            incumbents.floors_path(docs),
            json.dumps({STATIC_KEY: 0.5}, indent=1),
            lambda: incumbents.update_floors(docs, {other: 0.25}),
        ),
    }


@pytest.mark.parametrize("damage", sorted(DAMAGED_FILES))
@pytest.mark.parametrize("writer", ["references.json", "floors"])
def test_a_merged_write_keeps_a_file_it_cannot_read(tmp_path, capsys, writer, damage):
    """A cache file unreadable as a whole (e.g. left with a merge's conflict markers) is not
    replaced by the new entries alone: its bytes are kept beside it, said in one line."""
    path, text, write = _cache_writers(tmp_path)[writer]
    raw = DAMAGED_FILES[damage](text).encode("utf-8", "surrogateescape")
    path.write_bytes(raw)
    write()
    kept = path.with_name(path.name + ".damaged")
    assert kept.read_bytes() == raw
    assert path.is_file() and path.read_text().strip().startswith("{")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(kept) in err[0]
    path.write_bytes(raw)  # damaged again: a second copy never replaces the first
    write()
    assert kept.read_bytes() == raw and path.with_name(path.name + ".damaged.1").read_bytes() == raw


def test_a_damaged_bound_cache_is_kept_aside(tmp_path, capsys):
    from uavrl.experiments.board import certified

    path = tmp_path / "bounds.json"
    raw = b'{"a": {"bound": 0.5'
    path.write_bytes(raw)
    certified.write_bounds(path, {})
    assert path.with_name("bounds.json.damaged").read_bytes() == raw
    assert path.read_text().strip() == "{}"


@pytest.mark.parametrize("same", ["--out", "--md"])
def test_learner_results_save_folder_is_not_a_report_file(tmp_path, capsys, no_work, same):
    """--save X --out X: the trained agents would fill folder X, then the report could not be written."""
    argv = ["--task", "paper-voice-v1", "--agent", "ppo_batch", "--out", str(tmp_path / "o.json")]
    argv += ["--md", str(tmp_path / "o.md")]
    argv += ["--save", str(tmp_path / ("o.json" if same == "--out" else "o.md"))]
    refused_module(capsys, "learner_results", argv, "--save", root=tmp_path)


@pytest.mark.parametrize(
    "pair", [("--channels", "--single"), ("--channels", "--batched"), ("--worlds", "--learners")]
)
def test_bench_refuses_two_modes_at_once(tmp_path, capsys, monkeypatch, pair):
    """Two measurement modes ran only the first, silently."""
    from refusals import refused
    from uavrl.experiments import bench

    monkeypatch.setattr(bench, "load_now", lambda: pytest.fail("measured"))
    refused(capsys, ["bench", "--quick", *pair], pair[0], pair[1])


def _journal_with_trials(path: Path, n: int) -> None:
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(path)))
    study = optuna.create_study(study_name="s", storage=storage, direction="maximize")
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=n)


@pytest.mark.parametrize("cut", [1, 7, 30])
def test_a_journal_torn_by_a_kill_mid_append_is_repaired_before_the_next_append(tmp_path, capsys, cut):
    """A writer SIGKILLed mid-append leaves a record without its line break; Optuna's next append
    joined it to the new record and the study could never be read again. check_storage cuts the
    torn record (never complete, never read) and keeps every complete one."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from uavrl.experiments import tune

    path = tmp_path / "journal.log"
    _journal_with_trials(path, 3)
    whole = path.read_bytes()
    path.write_bytes(whole[:-cut])  # the last record torn
    tune.check_storage(f"journal:{path}")
    assert "cut short" in capsys.readouterr().err
    storage = JournalStorage(JournalFileBackend(str(path)))
    study = optuna.load_study(study_name="s", storage=storage)
    before = len(study.trials)
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)  # an append after the repair
    again = optuna.load_study(study_name="s", storage=JournalStorage(JournalFileBackend(str(path))))
    assert len(again.trials) == before + 1 and before >= 2


@pytest.mark.parametrize(
    "text",
    [b"{\n", b"not a journal\n", b'{"op_code": 0}\nnot json\n{"op_code": 1}\n', b"plain text, no newline"],
)
def test_a_foreign_or_damaged_journal_is_refused_and_left_alone(tmp_path, capsys, text):
    from refusals import refused

    path = tmp_path / "journal.log"
    path.write_bytes(text)
    argv = ["tune", "--agent", "ppo", "--task", "paper-v1", "--study-dir", str(tmp_path / "study")]
    refused(capsys, [*argv, "--storage", f"journal:{path}"], "--storage", "journal")
    assert path.read_bytes() == text and not (tmp_path / "study").exists()


KILL_BETWEEN_RENAMES = """
import os, signal, sys
from pathlib import Path
from uavrl.experiments.board import runs

real = os.replace

def replace(src, dst, *a, **k):
    if ".partial-" in Path(src).name:  # the staging folder itself, not a file written into it
        os.kill(os.getpid(), signal.SIGKILL)  # the old run moved aside, the new one not yet in place
    return real(src, dst, *a, **k)

os.replace = replace
runs._commit(Path(sys.argv[1]), '{"new": 1}', '{"manifest": "new"}')
"""


def test_a_run_killed_between_its_two_renames_keeps_the_new_run(tmp_path):
    """Replacing a finished run: a SIGKILL after the old run moved aside and before the new one
    was renamed into place left no run directory; the next sweep's clear_partial deleted both."""
    import subprocess
    import sys

    from uavrl.experiments.board import runs

    run_dir = tmp_path / "runs" / "task" / "agent" / "layout1000-seed0"
    run_dir.mkdir(parents=True)
    (run_dir / runs.RESULT_FILE).write_text('{"old": 1}')
    (run_dir / runs.MANIFEST_FILE).write_text('{"manifest": "old"}')
    child = subprocess.run([sys.executable, "-c", KILL_BETWEEN_RENAMES, str(run_dir)], check=False)
    assert child.returncode == -9 and not run_dir.exists()  # the torn moment
    runs.clear_partial(tmp_path / "runs")
    assert (run_dir / runs.RESULT_FILE).read_text() == '{"new": 1}'
    assert not list(run_dir.parent.glob(".*"))  # nothing left beside it


def test_a_run_moved_aside_without_a_complete_new_one_is_restored(tmp_path):
    from uavrl.experiments.board import runs

    parent = tmp_path / "runs" / "task" / "agent"
    old, staged = parent / ".run.old-7", parent / ".run.partial-7"
    old.mkdir(parents=True)
    (old / runs.RESULT_FILE).write_text("kept")
    (old / runs.MANIFEST_FILE).write_text("{}")
    staged.mkdir()
    (staged / runs.RESULT_FILE).write_text("half")  # no manifest: never complete
    runs.clear_partial(tmp_path / "runs")
    assert (parent / "run" / runs.RESULT_FILE).read_text() == "kept"
    assert not old.exists() and not staged.exists()


def test_headroom_without_a_plan_cache_says_how_to_measure(tmp_path, capsys):
    """--docs of a folder with no plan cache measured no layout and wrote a table of tasks 'not
    measured' over the old one; it is refused, naming --first and --all."""
    from refusals import refused

    (tmp_path / "docs").mkdir()
    argv = ["headroom", "--tasks", "paper-v1", "--docs", str(tmp_path / "docs")]
    refused(capsys, argv, "--docs", "--first", root=tmp_path)
