"""Hostile inputs to this round's command-line surfaces: one clear ConfigError, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from uavrl.experiments import learner_results

from uavrl.core.errors import ConfigError

BASE = ["--task", "paper-v1", "--agent", "random_walk", "--episodes", "1"]


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--seeds", "a,b"], "--seeds"),
        (["--seeds", "0,,1"], "--seeds"),
        (["--layout-ids", "1000,x"], "--layout-ids"),
        (["--layouts", "0"], "--layouts"),
        (["--layouts", "-1"], "--layouts"),
        (["--layouts", "99"], "--layouts"),
    ],
)
def test_learner_results_refuses_bad_lists(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], field: str
) -> None:
    from uavrl.core.errors import run_module

    out = tmp_path / "o.json"
    with pytest.raises(SystemExit) as stop:  # as `python -m` runs it: exit 2, one line
        run_module(lambda: learner_results.main([*BASE, "--out", str(out), *extra]))
    text = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and field in text and "\n" not in text
    assert not out.exists()


def test_learner_results_save_onto_a_file_keeps_it(tmp_path: Path) -> None:
    keep = tmp_path / "keep.txt"
    keep.write_text("keep")
    with pytest.raises(ConfigError, match="--save"):
        learner_results.main([*BASE, "--out", str(tmp_path / "o.json"), "--save", str(keep)])
    assert keep.read_text() == "keep"


NAN = float("nan")


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("channel", "a2g_shadowing", 1),
        ("channel", "a2g_shadowing", "bogus"),
        ("channel", "a2g_shadowing", None),
        ("channel", "a2g_shadowing_corr_m", NAN),
        ("channel", "a2g_shadowing_corr_m", -5.0),
        ("channel", "a2g_shadowing_corr_m", True),
        ("channel", "a2g_shadowing_corr_m", "10"),
        ("channel", "backhaul_model", ["uma_av"]),
        ("channel", "backhaul_model", "nope"),
        ("channel", "backhaul_threshold_db", NAN),
        ("channel", "backhaul_threshold_db", float("inf")),
        ("channel", "backhaul_threshold_db", -51.0),
        ("channel", "backhaul_threshold_db", True),
        ("aftershock", "response", "Recluster"),
        ("aftershock", "response", 3),
    ],
)
def test_new_task_options_refuse_bad_values(section: str, key: str, value: object) -> None:
    from uavrl.core.config import from_dict

    with pytest.raises(ConfigError) as err:
        from_dict({section: {key: value}})
    text = str(err.value)
    assert f"{section}.{key}" in text and "allowed" in text and "\n" not in text


@pytest.mark.parametrize("value", ["fp16", "nan", "1", "BF16"])
def test_ppo_batch_precision_refuses_unknown(
    tmp_path: Path, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from uavrl.experiments.cli import main as cli

    out = tmp_path / "run"
    rc = cli(
        [
            "train",
            "--agent",
            "ppo_batch",
            "--task",
            "paper-v1",
            "--episodes",
            "1",
            "-p",
            f"precision={value}",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc != 0 and "precision" in err and "fp32, bf16" in err and "\n" not in err
    assert "Traceback" not in err and not out.exists()


def test_env_view_operations_cannot_be_extended_by_an_agent() -> None:
    """Adding an operation that returns its argument would hand the agent the world."""
    import uavrl.agents.env_view as view_module

    from uavrl.tasks.registry import get_task, make_simulator

    task = get_task("paper-v1")
    env = view_module.EnvView(lambda: make_simulator(task, task.train_layouts[0]))
    for ops in (view_module._SIM_OPS, view_module._BATCH_OPS):
        with pytest.raises(TypeError):
            ops["grab"] = lambda world: world  # type: ignore[index]
    with pytest.raises(KeyError):
        env._call("grab")
