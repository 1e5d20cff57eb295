"""Tampered files, through the one reader: every loader refuses a FIFO, a device, a link out of
its directory, an .npz whose header claims more than the cap, a zip bomb, pickled objects and
damaged values in one line naming the file, before allocating anything; tampered Optuna studies
end in one line too.

Command-line cases: exit status 2, at most 3 lines on stderr, no traceback, the files as they
were. The loader table covers every reader (JSON, .npz, torch, CSV, YAML, scenario) and every
agent's own load / restore.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments.cli import main

from uavrl.core import loaders
from uavrl.core.errors import FileError, UavrlError

TRAIN = [
    "train",
    "--episodes",
    "2",
    "--eval-episodes",
    "1",
    "-o",
    "uav.battery_steps=5",
    "-o",
    "users.n_users=40",
]


def _npy_header(shape: tuple[int, ...], dtype: str = "<f8") -> bytes:
    """A version-1.0 .npy header claiming ``shape`` (the data itself left out)."""
    header = repr({"descr": dtype, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


def _huge_header_npz(path: Path) -> None:
    """342 bytes whose only array claims 10**11 float64 (745 GiB)."""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("q.npy", _npy_header((10**11,)))


def _zip_bomb(path: Path) -> None:
    """A few MB that expand to 3 GiB of zeros (more than the uncompressed cap)."""
    with (
        zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as z,
        z.open("q.npy", "w", force_zip64=True) as fh,
    ):
        fh.write(_npy_header((3 * 1024**3 // 8,)))
        block = b"\0" * (1 << 24)
        for _ in range(3 * 1024**3 // len(block)):
            fh.write(block)


def _lying_member(path: Path) -> None:
    """A header claiming 1000 floats over a member holding 10."""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("q.npy", _npy_header((1000,)) + b"\0" * 80)


def _objects(path: Path) -> None:
    np.savez(path, q=np.array([{"a": 1}], dtype=object))


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _zero(path: Path) -> None:
    path.symlink_to("/dev/zero")


def _out_link(path: Path) -> None:
    target = path.parent.parent / ("outside" + path.suffix)
    with open(target, "wb") as fh:
        np.savez(fh, q=np.zeros(3))
    path.symlink_to(target)


NPZ = {
    "a FIFO": (_fifo, "FIFO"),
    "a link to /dev/zero": (_zero, "link out of its directory"),
    "a link out of its directory": (_out_link, "out of its directory"),
    "a header claiming 745 GiB": (_huge_header_npz, "declares"),
    "a member shorter than its header": (_lying_member, "the member holds"),
    "pickled objects": (_objects, "pickled objects"),
    "a directory": (lambda p: p.mkdir(), "directory"),
    "empty": (lambda p: p.write_bytes(b""), "not an .npz"),
}


@pytest.mark.parametrize("name", sorted(NPZ))
def test_read_npz_refuses_before_allocating(tmp_path, name):
    make, words = NPZ[name]
    (tmp_path / "d").mkdir()
    path = tmp_path / "d" / "agent.npz"
    make(path)
    with pytest.raises(FileError, match=words) as info:
        loaders.read_npz(path, "agent file")
    assert "agent.npz" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.slow
def test_a_zip_bomb_is_refused_by_its_declared_size(tmp_path):
    path = tmp_path / "agent.npz"
    _zip_bomb(path)
    assert path.stat().st_size < 20 * 1024**2
    with pytest.raises(FileError, match="expands to"):
        loaders.read_npz(path, "agent file")


READERS = {
    "read_json": lambda p: loaders.read_json(p, "status file"),
    "read_torch": lambda p: loaders.read_torch(p, "agent file"),
    "read_text": lambda p: loaders.read_text(p, "CSV file"),
    "read_bytes": lambda p: loaders.read_bytes(p, "file"),
}


@pytest.mark.parametrize(
    "kind", ["a FIFO", "a link to /dev/zero", "a link out of its directory", "a directory"]
)
@pytest.mark.parametrize("reader", sorted(READERS))
def test_every_reader_refuses_what_is_not_a_regular_file(tmp_path, reader, kind):
    (tmp_path / "d").mkdir()
    path = tmp_path / "d" / "f.json"
    NPZ[kind][0](path)
    with pytest.raises(FileError, match=NPZ[kind][1]):
        READERS[reader](path)


def test_a_file_over_the_cap_is_refused_before_reading(tmp_path, monkeypatch):
    path = tmp_path / "f.json"
    path.write_text("{}" + " " * 100)
    monkeypatch.setattr(loaders, "MAX_JSON_BYTES", 50)
    with pytest.raises(FileError, match="too large"):
        loaders.read_json(path, "status file")


@pytest.mark.parametrize(
    "state", ['{"bit_generator": "PCG64", "state": {"state": -1, "inc": 1e400}}', "[1]", "{", '"MT19937"']
)
def test_a_damaged_rng_state_is_one_line_and_changes_nothing(tmp_path, state):
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    with pytest.raises(FileError, match="RNG state"):
        loaders.set_rng_state(rng.bit_generator, state, tmp_path / "c.npz", "checkpoint file")
    assert rng.bit_generator.state == before


# ----------------------------------------------------------------------------- the command line
@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("runs")
    for agent in ("tabular", "cem_placement", "dqn"):
        assert main([*TRAIN, "--agent", agent, "--out", str(d / agent), "--no-planner"]) == 0
    return d


def _copy(runs: Path, tmp_path: Path, agent: str) -> Path:
    dst = tmp_path / agent
    shutil.copytree(runs / agent, dst, symlinks=True)
    return dst


def _checkpoint(run: Path) -> Path:
    commit = json.loads((run / "checkpoint" / "commit.json").read_text())
    return run / "checkpoint" / commit["checkpoint"] / "agent"


def _unfinish(run: Path) -> None:
    path = run / "checkpoint" / "commit.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "finished": False}))


def _nan_eval(run: Path) -> None:
    lines = (run / "eval.csv").read_text().splitlines()
    cells = lines[1].split(",")
    cells[lines[0].split(",").index("coverage_final")] = "nan"
    (run / "eval.csv").write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")


def _coverage_7(run: Path) -> None:
    _nan_eval(run)
    (run / "eval.csv").write_text((run / "eval.csv").read_text().replace(",nan,", ",7.5,"))


def _pt(make):
    def change(run: Path) -> None:
        (run / "agent.pt").unlink()
        make(run / "agent.pt")

    return change


def _npz(make, checkpoint: bool = False):
    def change(run: Path) -> None:
        if checkpoint:
            _unfinish(run)
            path = _checkpoint(run)
        else:
            path = run / "agent.npz"
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
        make(path)

    return change


def _cem_counter(key: str, value):
    def change(run: Path) -> None:
        _unfinish(run)
        path = _checkpoint(run)
        with np.load(path) as z:
            data = dict(z)
        data[key] = value
        with open(path, "wb") as fh:
            np.savez(fh, **data)

    return change


CLI = {
    "tabular agent.npz a FIFO": ("tabular", _npz(_fifo), ["evaluate"], "FIFO"),
    "tabular agent.npz claiming 745 GiB": ("tabular", _npz(_huge_header_npz), ["evaluate"], "declares"),
    "tabular checkpoint claiming 745 GiB": (
        "tabular",
        _npz(_huge_header_npz, checkpoint=True),
        ["train", "--resume"],
        "declares",
    ),
    "tabular checkpoint with an RNG out of range": (
        "tabular",
        _cem_counter(
            "rng",
            np.array(
                '{"bit_generator": "PCG64", "state": {"state": -5, "inc": 3}, "has_uint32": 0, "uinteger": 0}'
            ),
        ),
        ["train", "--resume"],
        "rng",
    ),  # fmt: skip
    "cem agent.npz claiming 745 GiB": ("cem_placement", _npz(_huge_header_npz), ["evaluate"], "declares"),
    "cem checkpoint with a negative episode": (
        "cem_placement",
        _cem_counter("episode", np.array(-3)),
        ["train", "--resume"],
        "checkpoint file",
    ),
    "cem checkpoint with an overflowing RNG": (
        "cem_placement",
        _cem_counter(
            "rng", np.array('{"bit_generator": "PCG64", "state": {"state": ' + "9" * 60 + ', "inc": 1}}')
        ),
        ["train", "--resume"],
        "checkpoint file",
    ),
    "dqn agent.pt a FIFO": ("dqn", _pt(_fifo), ["evaluate"], "FIFO"),
    "dqn agent.pt a device": ("dqn", _pt(_zero), ["evaluate"], "link out of its directory"),
    "dqn agent.pt a link out of the run": ("dqn", _pt(_out_link), ["evaluate"], "out of its directory"),
    "NaN in eval.csv": ("tabular", _nan_eval, ["summarize-run"], "coverage_final"),
    "coverage 7.5 in eval.csv": ("tabular", _coverage_7, ["summarize-run"], "coverage_final"),
}


@pytest.mark.parametrize("name", sorted(CLI))
def test_a_tampered_run_file_is_one_line_exit_2_and_changes_nothing(runs, tmp_path, capsys, name):
    agent, change, command, words = CLI[name]
    run = _copy(runs, tmp_path, agent)
    change(run)
    if command == ["summarize-run"]:
        from uavrl.experiments import records

        with pytest.raises(FileError, match=words):
            records.read_csv(run / "eval.csv")
        return
    before = {str(p): (p.lstat().st_mode, p.lstat().st_size, p.lstat().st_mtime_ns) for p in run.rglob("*")}
    code = main([*command, str(run)])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3 and "Traceback" not in err, err
    assert words in err, err
    after = {str(p): (p.lstat().st_mode, p.lstat().st_size, p.lstat().st_mtime_ns) for p in run.rglob("*")}
    assert after == before


def test_a_fifo_agent_pt_is_not_called_missing(runs, tmp_path, capsys):
    run = _copy(runs, tmp_path, "dqn")
    _pt(_fifo)(run)
    assert main(["evaluate", str(run)]) == 2
    err = capsys.readouterr().err
    assert "FIFO" in err and "missing" not in err


# ----------------------------------------------------------------------------- studies
TUNE = ["tune", "--agent", "cem_placement", "--episodes", "1", "--rungs", "1", "--eval-episodes", "1"]


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("study") / "s"
    assert main([*TUNE, "--trials", "1", "--study-dir", str(d)]) == 0
    return d


def _tamper_study(change):
    def apply(d: Path) -> None:
        import optuna

        s = optuna.load_study(study_name="cem_placement-paper", storage=f"sqlite:///{d / 'study.db'}")
        change(s)

    return apply


def _foreign_distribution(d: Path) -> None:
    """The stored distribution of a parameter replaced in the database (optuna's API refuses it)."""
    import sqlite3

    text = json.dumps({"name": "CategoricalDistribution", "attributes": {"choices": ["a", "b"]}})
    with sqlite3.connect(d / "study.db") as db:
        db.execute("UPDATE trial_params SET distribution_json = ? WHERE param_name = 'population'", (text,))


def _cpus_text(s) -> None:
    import optuna

    s.add_trial(
        optuna.trial.create_trial(
            params=s.trials[0].params,
            distributions=s.trials[0].distributions,
            value=0.1,
            user_attrs={"cpus": "two"},
        )
    )


STUDY = {
    "a budget stored as text": (_tamper_study(lambda s: s.set_user_attr("budget", "x")), "damaged budget"),
    "a budget missing keys": (
        _tamper_study(lambda s: s.set_user_attr("budget", {"agent": 1})),
        "damaged budget",
    ),
    "a changed distribution": (_foreign_distribution, "damaged"),
    "cpus as text": (_tamper_study(_cpus_text), "damaged"),
    "study.db not a database": (lambda d: (d / "study.db").write_bytes(b"garbage" * 100), "--storage"),
}


@pytest.mark.parametrize("name", sorted(STUDY))
def test_a_tampered_study_is_one_line(study, tmp_path, capsys, name):
    d = tmp_path / "s"
    shutil.copytree(study, d)
    change, words = STUDY[name]
    change(d)
    capsys.readouterr()
    code = main([*TUNE, "--trials", "1", "--study-dir", str(d), "--ship", str(tmp_path / "best.yaml")])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3 and "Traceback" not in err, err
    assert words in err, err
    assert not (tmp_path / "best.yaml").exists()


@pytest.mark.parametrize("kind", ["a folder", "not UTF-8"])
def test_a_command_log_tune_cannot_append_to_refuses_before_the_study_is_stored(tmp_path, capsys, kind):
    """A ``command.txt`` that ``append_line`` would refuse is refused before ``study.db`` is made:
    the study directory holds afterwards exactly what it held."""
    d = tmp_path / "s"
    d.mkdir()
    log = d / "command.txt"
    if kind == "a folder":
        log.mkdir()
    else:
        log.write_bytes(b"\xff\xfe uavrl tune\n")
    before = sorted(p.name for p in d.rglob("*"))
    code = main([*TUNE, "--trials", "1", "--study-dir", str(d)])
    err = capsys.readouterr().err
    assert code == 2 and "command.txt" in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in d.rglob("*")) == before  # no study.db left behind


def test_a_storage_password_is_masked_on_stderr(tmp_path, capsys):
    code = main(
        [*TUNE, "--trials", "1", "--study-dir", str(tmp_path / "s"), "--storage", "sqlite://u:hunter2@/x"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "hunter2" not in err and "***" in err, err


def test_tune_cem_placement_runs_its_trials_through_the_cli(study):
    """The CLI's fixed torch_threads is given only to agents that take it: cem_placement's trial
    finished (it failed every trial before)."""
    rows = (study / "trials.csv").read_text().splitlines()
    assert len(rows) == 2 and ",COMPLETE," in rows[1]
    best = (study / "best.yaml").read_text()
    assert "torch_threads" not in best and "population" in best


def test_errors_are_one_line_and_say_what_is_allowed():
    err = FileError("agent file", "/x/agent.npz", "a FIFO, not a regular file", "a regular file")
    assert isinstance(err, UavrlError) and "\n" not in str(err) and "allowed" in str(err)
