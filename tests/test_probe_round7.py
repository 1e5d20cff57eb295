"""Hostile inputs to this round's new surfaces, by category.

``learner_results --resume``: every finished-seed file in ``<out>.seeds/`` damaged (empty,
truncated, binary, a folder), foreign (another study's settings, another seed, other layouts,
scores that are not numbers, no curve) is refused in one line naming the file, before any seed
trains, and nothing in the folder changes; a ``--resume`` with fewer seeds keeps the others'
files.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from refusals import snapshot
from test_learner_resume import fake_run
from uavrl.experiments import learner_results as lr
from uavrl.experiments.seed_files import seeds_folder

from uavrl.core.errors import run_module

ARGV = ["--task", "paper-voice-v1", "--layouts", "2", "--episodes", "4", "--eval-every", "2"]


@pytest.fixture
def trained(monkeypatch) -> list:
    """The training replaced by :func:`fake_run`; the (seed, trained_on) of every run trained."""
    calls: list = []

    def run_seed(task, name, params, seed, episodes, every, layouts, train_on=None, **kwargs):
        calls.append((seed, train_on))
        return fake_run(task, name, params, seed, episodes, every, layouts, train_on, **kwargs)

    monkeypatch.setattr(lr, "run_seed", run_seed)
    return calls


def _finished_seed(tmp_path: Path, trained: list) -> dict:
    """A real finished seed 1 file of ``ARGV --seeds 1`` (a study killed after it)."""
    out = tmp_path / "one.json"
    folder = seeds_folder(out)
    keep = {}
    real = lr.write_finished

    def write(path, spec, run):
        real(path, spec, run)
        keep.update(json.loads(Path(path).read_text()))

    try:
        lr.write_finished = write
        assert lr.main([*ARGV, "--seeds", "1", "--out", str(out)]) == 0
    finally:
        lr.write_finished = real
    assert not folder.exists()
    trained.clear()
    return keep


def _run(field: str, value) -> callable:
    def change(good: dict) -> bytes:
        run = dict(good["run"])
        if value is None:
            run.pop(field)
        else:
            run[field] = value
        return json.dumps({"spec": good["spec"], "run": run}).encode()

    return change


DAMAGED = {
    "empty": lambda g: b"",
    "truncated": lambda g: json.dumps(g).encode()[:60],
    "binary": lambda g: b"\xff\xfe\x00\x01",
    "a list": lambda g: b"[]",
    "NaN": lambda g: b'{"spec": NaN, "run": {}}',
    "no spec": lambda g: json.dumps({"run": g["run"]}).encode(),
    "other settings": lambda g: json.dumps({"spec": {**g["spec"], "episodes": 9}, "run": g["run"]}).encode(),
    "layout keys not integers": _run("agent", {"x": 0.5, "y": 0.5}),
    "scores a list": _run("circle", [0.1, 0.2]),
    "scores text": _run("agent", {"1000": "high", "1001": "low"}),
    "scores on other layouts": _run("agent", {"1000": 0.5}),
    "no curve": _run("curve", None),
    "empty curve": _run("curve", []),
    "curve of text": _run("curve", ["x"]),
    "another seed's run": _run("seed", 7),
    "a per-layout run": _run("trained_on", 1000),
    "no baseline": _run("baseline", None),
}


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_resume_refuses_a_damaged_or_foreign_seed_file_before_training(
    case, tmp_path, trained, capsys
) -> None:
    good = _finished_seed(tmp_path, trained)
    out = tmp_path / "r.json"
    folder = seeds_folder(out)
    folder.mkdir()
    (folder / "seed1.json").write_bytes(DAMAGED[case](good))
    before = snapshot(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        run_module(lambda: lr.main([*ARGV, "--seeds", "0,1", "--out", str(out), "--resume"]))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "seed1.json" in err, err
    assert trained == []  # refused before seed 0 trained, not after it
    assert snapshot(tmp_path) == before


def _seed1_finished(tmp_path, trained) -> tuple[Path, Path]:
    """The study's --out and its seeds folder holding a finished seed 1 of the same settings."""
    out = tmp_path / "r.json"
    folder = seeds_folder(out)
    good = _finished_seed(tmp_path, trained)
    folder.mkdir()
    (folder / "seed1.json").write_text(json.dumps(good))
    return out, folder


def test_resume_reads_back_a_good_seed_file(tmp_path, trained) -> None:
    out, folder = _seed1_finished(tmp_path, trained)
    assert lr.main([*ARGV, "--seeds", "0,1", "--out", str(out), "--resume"]) == 0
    assert trained == [(0, None)]
    assert json.loads(out.read_text())["resumed"] == ["seed1.json"]
    assert not folder.exists()


def test_resume_with_fewer_seeds_keeps_the_other_seeds_files(tmp_path, trained) -> None:
    out, folder = _seed1_finished(tmp_path, trained)
    assert lr.main([*ARGV, "--seeds", "0", "--out", str(out), "--resume"]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["seed1.json"]  # not this command's: kept


ABLATION = {
    "task": "paper-voice-v1",
    "agent": "mappo_batch",
    "params": {},
    "seed": 0,
    "train": [1],
    "validation": [2],
    "circle": 0.5,
    "curve": [{"episodes": 1, "uav_transitions": 2, "train_s": 1.0, "mean": 0.4, "minus_circle": -0.1}],
}


@pytest.mark.parametrize(
    "argv",
    [
        ["--render", "a.json", "--md", "a.json"],
        ["--render", "a.json", "--md", "./sub/../a.json"],
        ["--out", "x.json", "--md", "x.json"],
        ["--out", "x.json", "--md", "./x.json"],
        ["--render", "a.json", "--md", "p.md", "--out", "x.json"],
        ["--render", "a.json"],
    ],
)
def test_pool_ablation_never_writes_its_page_over_a_json_file(argv, tmp_path, monkeypatch, capsys) -> None:
    from uavrl.experiments import pool_ablation

    monkeypatch.setattr(pool_ablation, "run", lambda *a, **k: pytest.fail("trained before refusing"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.json").write_text(json.dumps(ABLATION))
    (tmp_path / "x.json").write_text("an earlier result\n")
    before = snapshot(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        run_module(lambda: pool_ablation.main(["--task", "paper-voice-v1", *argv]))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "--md" in err or "--render" in err, err
    assert snapshot(tmp_path) == before


def _dead_pid() -> int:
    """The PID of a process that has ended (reaped)."""
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_page_write_leaves_another_running_writers_staged_set_alone(tmp_path) -> None:
    import subprocess
    import sys

    from uavrl.experiments.board.page_files import PAGE_MANIFEST, STAGING_PREFIX, check_page, write_page

    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        staging = tmp_path / f"{STAGING_PREFIX}{other.pid}"  # staging, its manifest not yet written
        (staging / "leaderboard").mkdir(parents=True)
        (staging / "leaderboard.md").write_text("half of the other set\n")
        dead = tmp_path / f"{STAGING_PREFIX}{_dead_pid()}"  # killed while staging: removed
        dead.mkdir()
        (dead / "leaderboard.md").write_text("stale\n")
        write_page(tmp_path, {"leaderboard.md": "mine\n"}, "d")
        assert (staging / "leaderboard.md").read_text() == "half of the other set\n"
        assert not dead.exists()
        assert check_page(tmp_path) == [] and (tmp_path / "leaderboard.md").read_text() == "mine\n"
        assert not (tmp_path / PAGE_MANIFEST).read_text().count("half")
    finally:
        other.kill()
        other.wait()


@pytest.mark.parametrize("rel", ["../outside.md", "/etc/hostname", "leaderboard/../../outside.md", ""])
def test_a_staged_manifest_naming_a_path_outside_the_page_folder_is_never_renamed(rel, tmp_path) -> None:
    from uavrl.experiments.board.page_files import PAGE_MANIFEST, STAGING_PREFIX, check_page, finish_staged

    page = tmp_path / "docs"
    staging = page / f"{STAGING_PREFIX}{_dead_pid()}"
    (staging / "leaderboard").mkdir(parents=True)
    (staging / PAGE_MANIFEST).write_text(json.dumps({"runs_digest": "x", "files": {rel: "0" * 64}}))
    (tmp_path / "outside.md").write_text("not the page's\n")
    inode = (tmp_path / "outside.md").stat().st_ino
    assert finish_staged(page) == 0 and not staging.exists()  # the damaged staged set removed
    assert (tmp_path / "outside.md").stat().st_ino == inode  # and nothing moved
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["docs", "outside.md"]
    (page / "leaderboard").mkdir()
    (page / PAGE_MANIFEST).write_text(json.dumps({"runs_digest": "x", "files": {rel: "0" * 64}}))
    assert check_page(page) == [f"{rel}: not a path below the page folder"]


@pytest.mark.parametrize(
    "body",
    [
        '{"fresh": {"layouts": {"x": [0.5]}}}',
        '{"fresh": {"layouts": {"1e9": [0.5]}}}',
        '{"fresh": {"layouts": {"-5": [0.5]}}}',
        '{"fresh": {"layouts": {"\\u0661": [0.5]}}}',
        '{"fresh": {"layouts": [1.5]}}',
        '{"fresh": "abc"}',
        "[1]",
    ],
)
def test_fresh_refs_refuses_a_foreign_run_result_before_planning(body, tmp_path, monkeypatch, capsys) -> None:
    from uavrl.experiments.board import fresh_refs

    monkeypatch.setattr(fresh_refs, "reference", lambda *a, **k: pytest.fail("planned before refusing"))
    (tmp_path / "docs" / "leaderboard").mkdir(parents=True)
    (tmp_path / "docs" / "leaderboard" / "references.json").write_text("{}\n")
    run = tmp_path / "out" / "runs" / "paper-voice-v1" / "a" / "b"
    run.mkdir(parents=True)
    (run / "result.json").write_text(body)
    argv = ["--out", str(tmp_path / "out"), "--tasks", "paper-voice-v1", "--docs", str(tmp_path / "docs")]
    before = snapshot(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        run_module(lambda: fresh_refs.main(argv))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "result.json" in err and "fresh.layouts" in err, err
    assert snapshot(tmp_path) == before


@pytest.fixture(scope="module")
def stored_run(tmp_path_factory):
    """One finished tabular leaderboard run (two budget points) under ``<root>/runs/``."""
    from uavrl.experiments.board.runs import cell_runs, execute
    from uavrl.experiments.board.sweep import RUNS_DIR

    from uavrl.tasks.registry import get_task

    root = tmp_path_factory.mktemp("board")
    task = get_task("paper-1level")
    spec = cell_runs(task, "tabular", [task.eval_layouts[0]], "episodes", (1, 2))[0]
    execute(spec, root / RUNS_DIR)
    return root, str(spec.directory(root / RUNS_DIR).relative_to(root / RUNS_DIR))


def _copy_board(stored_run, tmp_path) -> tuple[Path, str]:
    import shutil

    root, name = stored_run
    shutil.copytree(root, tmp_path / "board")
    other = str(Path(name).with_name("copy"))
    shutil.copytree(tmp_path / "board" / "runs" / name, tmp_path / "board" / "runs" / other)
    return tmp_path / "board", other


def _damage_result(run: Path, text: str) -> None:
    (run / "result.json").write_text(text)


def _damage_manifest(run: Path, text: str) -> None:
    (run / "manifest.json").write_text(text)


REPRODUCE_DAMAGE = {
    "result without points": (_damage_result, '{"rows": []}', ["--runs", "result.json holds no points"]),
    "result points text": (_damage_result, '{"points": "abc"}', ["--runs"]),
    "result not JSON": (_damage_result, '{"points": [', ["result"]),
    "manifest without spec": (_damage_manifest, '{"code": {}}', ["--runs", "no run spec"]),
    "manifest spec a number": (_damage_manifest, '{"spec": 5}', ["--runs", "no run spec"]),
    "manifest spec foreign": (_damage_manifest, '{"spec": {"task": "paper-1level"}}', ["--runs"]),
}


@pytest.mark.parametrize("case", sorted(REPRODUCE_DAMAGE))
def test_reproduce_checks_every_run_before_re_running_the_first(
    case, stored_run, tmp_path, monkeypatch, capsys
) -> None:
    from uavrl.experiments.board import reproduce as rp

    monkeypatch.setattr(rp, "_train_and_evaluate", lambda *a, **k: pytest.fail("re-ran before refusing"))
    board, other = _copy_board(stored_run, tmp_path)
    damage, text, words = REPRODUCE_DAMAGE[case]
    damage(board / "runs" / other, text)
    before = snapshot(board)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        argv = ["--out", str(board), "--runs", f"{stored_run[1]},{other}", "--record"]
        run_module(lambda: rp.main(argv))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    assert snapshot(board) == before


@pytest.mark.parametrize("record", ['{"checks": 5}', '{"checks": "abc"}', "[]", "{", ""])
def test_reproduce_record_refuses_a_damaged_record_before_any_run(
    record, stored_run, tmp_path, monkeypatch, capsys
) -> None:
    from uavrl.experiments.board import reproduce as rp

    monkeypatch.setattr(rp, "_train_and_evaluate", lambda *a, **k: pytest.fail("re-ran before refusing"))
    board, _ = _copy_board(stored_run, tmp_path)
    (board / rp.RECORD_FILE).write_text(record)
    before = snapshot(board)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        run_module(lambda: rp.main(["--out", str(board), "--runs", stored_run[1], "--record"]))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert rp.RECORD_FILE in err, err
    assert snapshot(board) == before


def test_reproduce_refuses_points_beyond_any_runs_budget_before_re_running(
    stored_run, tmp_path, monkeypatch, capsys
) -> None:
    from uavrl.experiments.board import reproduce as rp

    monkeypatch.setattr(rp, "_train_and_evaluate", lambda *a, **k: pytest.fail("re-ran before refusing"))
    board, other = _copy_board(stored_run, tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        argv = ["--out", str(board), "--runs", f"{stored_run[1]},{other}", "--points", "3"]
        run_module(lambda: rp.main(argv))
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "--points" in err and "1 to 2" in err, err


@pytest.mark.parametrize("kind", ["not UTF-8", "a folder"])
def test_append_line_refuses_a_file_it_cannot_read_and_keeps_it(kind, tmp_path) -> None:
    from uavrl.core.errors import FileError
    from uavrl.core.io import append_line

    path = tmp_path / "command.txt"
    if kind == "a folder":
        path.mkdir()
    else:
        path.write_bytes(b"\xff\xfe uavrl tune\n")
    before = snapshot(tmp_path)
    with pytest.raises(FileError, match="command.txt"):
        append_line(path, "uavrl tune --trials 2")
    assert snapshot(tmp_path) == before


def test_append_line_keeps_the_old_lines_and_ends_each_with_a_newline(tmp_path) -> None:
    from uavrl.core.io import append_line

    path = tmp_path / "command.txt"
    append_line(path, "a")
    path.write_text(path.read_text() + "b")  # a line without its newline
    append_line(path, "c")
    assert path.read_text() == "a\nb\nc\n"


@pytest.mark.parametrize(
    "tasks, words",
    [
        (["nope"], ["'nope'", "paper-voice-v1"]),
        (["paper-voic-v1"], ["did you mean 'paper-voice-v1'"]),
        (["paper-voice-v1", "paper-voice-v1"], ["--tasks", "each once"]),
    ],
)
@pytest.mark.parametrize("mode", [[], ["--all"], ["--first", "2"], ["--bounds-only"]])
def test_headroom_names_a_bad_task_before_anything_else(
    tasks, words, mode, tmp_path, monkeypatch, capsys
) -> None:
    from refusals import refused

    monkeypatch.chdir(tmp_path)  # no docs folder here: the task is still the error named
    refused(capsys, ["headroom", "--tasks", *tasks, *mode], *words, root=tmp_path)


def test_a_second_study_with_the_same_out_is_refused_while_the_first_runs(tmp_path, trained, capsys) -> None:
    import subprocess
    import sys

    from uavrl.experiments.lock import RunLock

    out = tmp_path / "r.json"
    folder = seeds_folder(out)
    holder = subprocess.Popen(  # another study holding the seeds folder's lock
        [
            sys.executable,
            "-c",
            f"from uavrl.experiments.lock import RunLock; import sys, time; "
            f"RunLock({str(folder)!r}).acquire(); print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
    )
    try:
        assert holder.stdout.readline().strip() == b"held"
        before = snapshot(tmp_path)
        capsys.readouterr()
        with pytest.raises(SystemExit) as stop:
            run_module(lambda: lr.main([*ARGV, "--seeds", "0", "--out", str(out), "--resume"]))
        err = capsys.readouterr().err
        assert stop.value.code == 2 and "--out" in err and str(holder.pid) in err, err
        assert trained == [] and snapshot(tmp_path) == before
    finally:
        holder.kill()
        holder.wait()
    assert lr.main([*ARGV, "--seeds", "0", "--out", str(out)]) == 0  # the lock died with its holder
    assert not folder.exists() and RunLock  # the folder and its lock file removed at the end
