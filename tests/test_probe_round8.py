"""Hostile inputs to this round's study pages: damaged files refused in one line, nothing written."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments.pool_ablation import main as ablation_main

from uavrl.core.errors import UavrlError

ABLATION = {
    "task": "generalize-v1",
    "agent": "ppo_batch",
    "params": {"centre_prior": 3.0},
    "seed": 0,
    "train": [0, 4],
    "validation": [47, 48],
    "circle": 0.7,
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
