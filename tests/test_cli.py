"""The CLI's happy paths: scenario, train, evaluate, summarize, agents, --help."""

from __future__ import annotations

import pytest
from uavrl.experiments.cli import build_parser, main


def test_scenario_prints_clusters_and_writes_the_map(tmp_path, capsys):
    out = tmp_path / "map.png"
    save = tmp_path / "s.npz"
    assert main(["scenario", "--preset", "paper", "--seed", "0", "--out", str(out), "--save", str(save)]) == 0
    text = capsys.readouterr().out
    assert "unserved (cs_m = 0): 200" in text
    assert "BIRCH clusters (threshold 1200 m): 8 -> 8 UAVs" in text
    assert "length 39.87 km" in text
    assert out.stat().st_size > 10_000 and save.exists()
    assert main(["scenario", "--load", str(save)]) == 0


def test_train_then_evaluate_then_summarize(tmp_path, capsys):
    run = tmp_path / "runs" / "tab"
    argv = [
        "train",
        "--agent",
        "tabular",
        "--episodes",
        "4",
        "--eval-episodes",
        "2",
        "-o",
        "uav.battery_steps=20",
        "--out",
        str(run),
    ]
    assert main(argv) == 0
    assert "finished: 4 episodes" in capsys.readouterr().out
    assert main(argv) == 2  # the directory exists now
    assert "--resume" in capsys.readouterr().err
    assert main(argv + ["--overwrite"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    assert "mean final coverage over 2 evaluation episodes" in capsys.readouterr().out
    assert main(["summarize", str(tmp_path / "runs")]) == 0
    assert "| tabular | 1/1 |" in capsys.readouterr().out


def test_agents_lists_the_registry(capsys):
    assert main(["agents"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert {"tabular", "dqn", "ppo", "greedy", "mec_hover", "random_walk"} <= set(names)
    # one column for the descriptions, the longest name included, and no RST markup
    starts = {len(line) - len(line[len(name) :].lstrip()) for line, name in zip(lines, names)}
    assert len(starts) == 1 and starts.pop() == max(map(len, names)) + 2
    assert not any("``" in line for line in lines)


COMMANDS = ["scenario", "train", "evaluate", "run", "summarize", "reproduce", "bench"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([command, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out.splitlines()) > 5
