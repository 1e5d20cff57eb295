"""One way to write a command: every subcommand is a module of uavrl.experiments.commands, listed
in one group of `uavrl --help`; the older `python -m` entry points run the same command."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest
from uavrl.experiments.cli import build_parser, main
from uavrl.experiments.commands import COMMANDS, GROUPS


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_every_subcommand_is_one_module_in_one_group():
    names = [m.NAME for m in COMMANDS]
    assert len(names) == len(set(names))
    assert set(_subparsers(build_parser())) == set(names)
    assert set(GROUPS) == {"run", "inspect", "benchmark"}
    for module in COMMANDS:
        assert callable(module.add_parser) and callable(module.run) and module.HELP


def test_help_lists_the_commands_by_group(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    for group, modules in GROUPS.items():
        start = lines.index(f"{group} commands:")
        listed = [line.split()[0] for line in lines[start + 1 : start + 1 + len(modules)]]
        assert listed == [m.NAME for m in modules]
    # the former python -m entry points are commands now
    assert {"marl-board", "dynamics-compare", "animate-dynamics", "bench", "bench-dynamics"} <= {
        m.NAME for m in COMMANDS
    }
    assert max(map(len, lines)) <= 100  # fits a terminal


def test_tune_without_optuna_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ImportError
    assert main(["tune", "--agent", "dqn", "--study-dir", str(tmp_path / "study")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Optuna" in err and "pip install" in err and "uavrl[tune]" in err
    assert not (tmp_path / "study").exists()


def test_a_python_m_entry_point_runs_the_same_command():
    done = subprocess.run(
        [sys.executable, "-m", "uavrl.experiments.marl_board", "--layouts", "0"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    assert done.stderr.strip().startswith("uavrl marl-board: error:") and "--layouts" in done.stderr


def test_a_task_without_a_layout_of_the_runs_size_pairs_each_layout_with_its_own_count():
    from uavrl.experiments.task_eval import no_layout_allowed

    from uavrl.tasks.registry import get_task

    text = no_layout_allowed(get_task("paper-voice-v1"), 8, {1000: 7, 1001: 6, 1002: 7})
    assert "layout 1000: 7, layout 1001: 6, layout 1002: 7" in text  # in layout order, not sorted counts
    assert "8 UAVs" in text and "uavrl train --task" in text


def test_a_run_of_an_agent_registered_in_another_process_says_why_it_cannot_be_read(tmp_path, capsys):
    from uavrl.agents import registry
    from uavrl.agents.baselines import MECHoverAgent

    run = tmp_path / "run"

    def factory(sim, params, seed):
        return MECHoverAgent(sim, params, seed)

    factory.track = MECHoverAgent.track  # a factory declares its track: planning, handed the simulator
    registry.register("my_hover", factory)
    try:
        argv = ["train", "--agent", "my_hover", "--episodes", "1", "--eval-episodes", "1"]
        assert main([*argv, "-o", "uav.battery_steps=5", "--no-summary", "--out", str(run)]) == 0
    finally:
        registry._registered.pop("my_hover")
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "'my_hover' is unknown to this process" in err and "register" in err and "entry point" in err


def test_evaluate_task_decides_learning_by_the_leaderboards_rule(monkeypatch):
    """An agent class that says learns = False is a non-learner for `evaluate --task` as for the
    leaderboard, whether or not it overrides save()."""
    from types import SimpleNamespace

    from uavrl.agents import registry
    from uavrl.agents.baselines import MECHoverAgent
    from uavrl.experiments.board.runs import learns
    from uavrl.experiments.task_eval import _learns

    class Saves(MECHoverAgent):
        learns = False

        def save(self, path):  # writes a file, learns nothing
            pass

    monkeypatch.setitem(registry._registered, "saves_but_learns_nothing", Saves)
    monkeypatch.setitem(registry._registered, "a_learner", type("L", (MECHoverAgent,), {}))
    for name in ("saves_but_learns_nothing", "a_learner", "mec_hover", "dqn"):
        run = SimpleNamespace(stored=SimpleNamespace(agent=SimpleNamespace(name=name)))
        assert _learns(run) == learns(name)
    assert not learns("saves_but_learns_nothing") and learns("dqn")


def test_a_missing_out_or_agent_is_said_in_words(tmp_path, capsys):
    assert main(["train", "--agent", "tabular"]) == 2
    err = capsys.readouterr().err.strip()
    want = "--out is missing: name the run directory to create, e.g. --out runs/my-first-run"
    assert err == f"uavrl train: error: {want}"
    assert main(["train", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavrl train: error: --agent is missing: ") and "None" not in err
    assert not (tmp_path / "r").exists()


def test_the_eta_weighs_runs_by_their_episodes(monkeypatch):
    """Two short runs of 50 episodes done out of 50 + 50 + 2000: the ETA is the 2000 episodes left
    at the rate of the 100 done, not one run left at the rate of two."""
    import io

    from uavrl.experiments import progress

    clock = iter([0.0, 10.0, 10.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    bar = progress.Progress(
        3, "runs", unit="run", stream=io.StringIO(), tty=False, every_s=1e9, work_total=2100
    )
    bar.update(2, work=100)
    line = bar.line()
    assert line.startswith("runs: 2/3 run (67%)") and "ETA 3m20s" in line  # 2000 ep x 10 s / 100 ep


def test_a_reduced_run_keeps_the_files_evaluation_points():
    from uavrl.experiments.commands.run import scaled_budget
    from uavrl.experiments.spec import parse_budget

    budget = parse_budget({"episodes": 500, "eval_episodes": 5, "eval_every": 100, "checkpoint_every": 250})
    small = scaled_budget(budget, 30)
    assert (small.episodes, small.eval_every, small.checkpoint_every) == (30, 6, 15)  # 5 and 2 points kept
    same = scaled_budget(budget, 400)  # evaluation still reached: unchanged
    assert (same.eval_every, same.checkpoint_every) == (100, 250)


@pytest.mark.slow
def test_run_prints_a_short_headline_and_leaves_the_tables_in_files(tmp_path, capsys):
    exp = tmp_path / "exp.yaml"
    exp.write_text(
        f"name: x\noutput: {tmp_path / 'out'}\nseeds: [0, 1]\n"
        "budget: {episodes: 6, eval_episodes: 1, eval_every: 100, checkpoint_every: 0}\n"
        "scenarios: [{name: a, preset: paper, overrides: {uav.battery_steps: 8}}]\n"
        "agents: [{name: tabular}, {name: random_walk}]\n"
    )
    assert main(["run", str(exp), "--episodes", "4"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) <= 10 and not any(line.startswith("|") for line in out)
    assert out[-1] == f"tables, CSVs and plots: {tmp_path / 'out' / 'summary' / 'summary.md'}"
    assert any(line.split()[:2] == ["a", "tabular"] for line in out)
    assert (tmp_path / "out" / "summary" / "summary.md").read_text().count("| tabular |") >= 1
    # eval_every 100 scaled to the 4 episodes: more than the final evaluation on the curve
    rows = (tmp_path / "out" / "a" / "tabular" / "seed0" / "eval.csv").read_text().splitlines()
    assert len(rows) - 1 >= 2


def test_an_interrupted_reproduction_names_the_command_that_resumes_it(monkeypatch, capsys):
    from uavrl.experiments import reproduce

    def interrupted(**kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "reproduce", interrupted)
    assert main(["reproduce", "--seeds", "0", "--jobs", "1"]) == 130
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.endswith("resume with: uavrl reproduce --mode quick --jobs 1 --seeds 0 --resume")


def test_the_eta_counts_the_runs_own_durations_two_at_a_time(monkeypatch):
    """The first run finishes after a long start-up: its own 100 s for 2000 episodes, two workers,
    28000 episodes left: 28000 / 2000 x 100 s / 2 = 700 s, whatever the wall-clock so far."""
    import io

    from uavrl.experiments import progress

    monkeypatch.setattr(progress.time, "perf_counter", iter([0.0, 300.0, 300.0]).__next__)
    bar = progress.Progress(
        16, "runs", unit="run", stream=io.StringIO(), tty=False, every_s=1e9, work_total=30000, parallel=2
    )
    bar.update(1, work=2000, seconds=100.0)
    assert "ETA 11m40s" in bar.line()
