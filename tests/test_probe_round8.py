"""Hostile inputs to this round's study pages: damaged files refused in one line, nothing written."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments.pool_ablation import main as ablation_main

from tests.test_pool_ablation import ABLATION as POOL_ABLATION
from uavrl.core.errors import UavrlError

ABLATION = {
    **{k: v for k, v in POOL_ABLATION.items() if k != "command"},
    "curve": [{"episodes": 160, "uav_transitions": 384000, "train_s": 80.4, "mean": 0.69, "minus_circle": 0}],
}


def _row(**change):
    return {**ABLATION, "curve": [{**ABLATION["curve"][0], **change}]}


@pytest.mark.parametrize(
    "record",
    [
        _row(mean=float("nan")),
        _row(minus_circle=float("inf")),
        _row(uav_transitions=float("nan")),
        {**ABLATION, "circle": float("nan")},
        {**ABLATION, "circle": "0.7"},
    ],
    ids=["mean NaN", "minus_circle inf", "transitions NaN", "circle NaN", "circle text"],
)
def test_pool_ablation_render_refuses_a_non_finite_number_and_keeps_the_page(tmp_path, record):
    src, md = tmp_path / "a.json", tmp_path / "a.md"
    src.write_text(json.dumps(record))  # Python's json writes NaN and Infinity, and reads them back
    md.write_text("kept")
    with pytest.raises(UavrlError, match="--render"):
        ablation_main(["--task", "generalize-v1", "--render", str(src), "--md", str(md)])
    assert md.read_text() == "kept"


@pytest.mark.parametrize(
    "damaged",
    [
        b'{"static": [{"task": "paper-voice-v1", "rows": [',
        b"<<<<<<< HEAD\n{}\n=======\n{}\n>>>>>>> x\n",
        b"\xff\xfe",
    ],
    ids=["torn", "merge conflict", "not UTF-8"],
)
def test_headroom_refuses_a_damaged_table_before_measuring_and_keeps_it(tmp_path, capsys, damaged):
    """A run merges its tasks into ``<out>/headroom.json``; a file there it cannot read would have
    been replaced by this run's rows alone (every other task's dropped): one line, exit 2, the
    file and the page untouched, nothing measured."""
    from uavrl.experiments import cli

    out = tmp_path / "out"
    out.mkdir()
    (out / "headroom.json").write_bytes(damaged)
    (out / "headroom.md").write_text("kept")
    code = cli.main(["headroom", "--tasks", "paper-voice-v1", "--layouts", "1000", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "headroom.json" in err and len(err.strip().splitlines()) == 1, err
    assert (out / "headroom.json").read_bytes() == damaged and (out / "headroom.md").read_text() == "kept"


def test_a_damaged_invocation_log_is_kept_aside_not_replaced_by_the_new_entry(tmp_path, capsys):
    """The page's provenance (every invocation that ran its runs) is appended to; an unreadable
    log was read as empty and overwritten by the new entry alone."""
    from uavrl.experiments.board import sweep

    log = tmp_path / sweep.INVOCATIONS_FILE
    log.parent.mkdir(parents=True, exist_ok=True)
    damaged = b'{"invocations": [{"tasks": ["paper-voice-v1"], "runs": 30}'  # cut short
    log.write_bytes(damaged)
    sweep.record_invocation(tmp_path, {"tasks": ["urban-voice-v1"], "runs": 1})
    assert (tmp_path / f"{sweep.INVOCATIONS_FILE}.damaged").read_bytes() == damaged
    assert [e["tasks"] for e in sweep.read_invocations(tmp_path)] == [["urban-voice-v1"]]
    assert "invocations" in capsys.readouterr().err


def test_placement_ascent_names_md_when_md_alone_is_not_writable(tmp_path):
    """``--md`` given without ``--out``: a page path that is a directory is refused naming
    ``--md`` (it was named ``--out``, a flag the command was not given), before any ascent."""
    from uavrl.experiments.placement_ascent import main

    from uavrl.core.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        main(["--task", "paper-voice-v1", "--layouts", "1", "--md", str(tmp_path)])
    assert err.value.field == "--md"


STUDY = "docs/learners/energy-v2-ppo_batch_fine_battery.json"


def _pop(*path):
    def change(record):
        obj = record
        for key in path[:-1]:
            obj = obj[key]
        obj.pop(path[-1])

    return change


RENDER_DAMAGE = {
    "a run without agent scores": _pop("runs", 0, "agent"),
    "a run without circle scores": _pop("runs", 0, "circle"),
    "a run without baseline scores (an older study)": _pop("runs", 0, "baseline"),
    "a NaN score": lambda r: r["runs"][0]["agent"].__setitem__(
        next(iter(r["runs"][0]["agent"])), float("nan")
    ),
    "a curve point without its mean": _pop("runs", 0, "curve", -1, "mean"),
    "a run without its seed": _pop("runs", 0, "seed"),
    "seeds on different layouts": lambda r: r["runs"][1]["agent"].popitem(),
    "no machine (an older study)": _pop("machine"),
    "no agent name": _pop("agent"),
}


@pytest.mark.parametrize("case", sorted(RENDER_DAMAGE))
def test_learner_results_render_refuses_a_damaged_study_before_writing(tmp_path, case):
    """``--render`` re-writes a page from a stored study: a damaged or older record was a
    traceback (one after ``--out`` had been rewritten); now one line naming the file, and
    neither output is touched."""
    from pathlib import Path

    from uavrl.experiments import learner_results as lr

    from uavrl.core.errors import ConfigError

    record = json.loads(Path(STUDY).read_text())
    RENDER_DAMAGE[case](record)
    src, out, md = tmp_path / "s.json", tmp_path / "o.json", tmp_path / "o.md"
    src.write_text(json.dumps(record))
    out.write_text("kept")
    md.write_text("kept")
    with pytest.raises(ConfigError) as err:
        lr.main(["--render", str(src), "--out", str(out), "--md", str(md)])
    assert err.value.field == "--render" and str(src) in str(err.value)
    assert out.read_text() == "kept" and md.read_text() == "kept"
