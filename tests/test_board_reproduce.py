"""A stored leaderboard run re-run on the current code to its first budget points
(:mod:`uavrl.experiments.board.reproduce`): the same rows when nothing changed, each difference named."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments.board import reproduce as rp
from uavrl.experiments.board.runs import RESULT_FILE, cell_runs, execute

from uavrl.core.errors import ConfigError
from uavrl.tasks.registry import get_task


def _tabular_run(tmp_path):
    task = get_task("paper-1level")  # tabular: a learner with two budget points, cheap per episode
    spec = cell_runs(task, "tabular", [task.eval_layouts[0]], "episodes", (1, 2))[0]
    execute(spec, tmp_path)
    return spec, spec.directory(tmp_path)


@pytest.mark.slow
def test_a_stored_run_re_run_to_its_first_point_gives_its_rows_and_a_changed_row_is_named(tmp_path) -> None:
    spec, run_dir = _tabular_run(tmp_path)
    out = rp.reproduce(run_dir, points=1)
    assert out["identical"] and out["differences"] == [] and out["budget"] == [1]
    assert out["spec_key"] == spec.key() and out["unit"] == "episodes"
    stored = json.loads((run_dir / RESULT_FILE).read_text())
    layout = next(iter(stored["points"][0]["layouts"]))
    was = stored["points"][0]["layouts"][layout]
    stored["points"][0]["layouts"][layout] = [0.123]
    stored["points"][0]["episodes"] = 99
    (run_dir / RESULT_FILE).write_text(json.dumps(stored))
    out = rp.reproduce(run_dir, points=1)
    assert not out["identical"]
    assert out["differences"] == [
        "point 0 episodes: stored 99, now 1",
        f"point 0 layout {layout}: stored [0.123], now {was}",
    ]
    with pytest.raises(ConfigError, match="--points"):
        rp.reproduce(run_dir, points=3)


def test_point_differences_compares_counts_and_every_layout() -> None:
    a = [
        {"budget": 10, "episodes": 1, "joint_steps": 5, "uav_steps": 10, "layouts": {"1": [0.5], "2": [0.4]}}
    ]
    assert rp.point_differences(a, a) == []
    b = [{**a[0], "uav_steps": 11, "layouts": {"1": [0.5], "3": [0.1]}}]
    assert rp.point_differences(a, b) == [
        "point 0 uav_steps: stored 10, now 11",
        "point 0 layout 2: stored [0.4], now None",
        "point 0 layout 3: stored None, now [0.1]",
    ]
    assert rp.point_differences(a, []) == ["points: 1 stored, 0 now"]


def test_the_record_keeps_one_check_per_run_and_commit_and_the_page_sentence_says_it(tmp_path) -> None:
    e = {
        "spec_key": "k1",
        "checked_commit": "c1",
        "task": "t-v1",
        "agent": "ppo_batch",
        "seed": 0,
        "budget": [100000],
        "unit": "UAV transitions",
        "stored_commit": "s0",
        "identical": True,
        "differences": [],
    }
    rp.record(tmp_path, [e])
    rp.record(tmp_path, [{**e, "identical": False, "differences": ["x"]}])  # the same check again
    rp.record(tmp_path, [{**e, "checked_commit": "c2"}])
    kept = rp.read_record(tmp_path)
    assert [(k["checked_commit"], k["identical"]) for k in kept] == [("c1", False), ("c2", True)]
    text = rp.record_sentence(kept)
    assert "1 differences" in text and "identical" in text and "do not reproduce" in text
    assert "Every re-run wrote" in rp.record_sentence(kept[1:]) and rp.record_sentence([]) == ""


def test_the_command_refuses_a_missing_run_in_one_line_before_running(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        rp.run_module(lambda: rp.main(["--out", str(tmp_path), "--runs", "nope/x/seed0"]))
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--runs" in err and "nope/x/seed0" in err


def test_a_check_stopped_part_way_keeps_the_runs_it_finished(tmp_path, monkeypatch) -> None:
    """--record writes each run's outcome as that run ends: the second run failing (a kill, a
    stop) leaves the first one's outcome in reproduced.json."""
    for name in ("t-v1/a/seed0", "t-v1/a/seed1"):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "manifest.json").write_text("{}")
    done = {"spec_key": "k0", "checked_commit": "c", "identical": True, "differences": [], "wall_time_s": 1.0}

    def fake(run_dir, points):
        if run_dir.name == "seed1":
            raise KeyboardInterrupt  # stopped during the second run
        return done

    monkeypatch.setattr(rp, "reproduce", fake)
    monkeypatch.setattr(rp, "load_run", lambda run_dir, points: None)  # the stub runs hold no spec
    with pytest.raises(KeyboardInterrupt):
        rp.main(["--out", str(tmp_path), "--runs", "t-v1/a/seed0,t-v1/a/seed1", "--record"])
    assert rp.read_record(tmp_path) == [done]
