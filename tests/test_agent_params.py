"""Agents with parameters from the command line: AGENT.key=value and agent@file."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments.agent_params import (
    AgentEntry,
    parse_agent,
    parse_agent_param,
    shipped_dir,
    with_params,
)

from uavrl.core.config import read_yaml_mapping
from uavrl.core.errors import ConfigError


def test_an_agent_param_is_agent_dot_key_equals_a_yaml_value():
    assert parse_agent_param("ppo.learning_rate=3e-4") == ("ppo", "learning_rate", 3e-4)
    assert parse_agent_param("ppo@ppo_tuned.net_arch=[64, 64]") == ("ppo@ppo_tuned", "net_arch", [64, 64])
    for bad in ("ppo=1", "learning_rate=1", ".x=1", "ppo.x"):
        with pytest.raises(ConfigError, match="AGENT.KEY=VALUE"):
            parse_agent_param(bad)


def test_agent_at_file_reads_a_shipped_file_or_a_path(tmp_path):
    entry = parse_agent("ppo@ppo_tuned_generalize")
    shipped = read_yaml_mapping(shipped_dir() / "ppo_tuned_generalize.yaml", "file")
    shipped.pop("variant")  # what makes the file a named configuration, not a hyperparameter
    assert entry == AgentEntry("ppo", "ppo@ppo_tuned_generalize", shipped, entry.source)
    own = tmp_path / "mine.yaml"
    own.write_text("gamma: 0.5\n")
    assert parse_agent(f"tabular_coarse@{own}").params == {"gamma": 0.5}
    assert parse_agent("mec_hover") == AgentEntry("mec_hover", "mec_hover")
    with pytest.raises(ConfigError, match="ppo_tuned_generalize"):  # the shipped files are listed
        parse_agent("ppo@nosuch")
    with pytest.raises(ConfigError, match="nosuch_agent"):
        parse_agent("nosuch_agent")


def test_a_param_for_a_name_applies_to_its_every_entry_one_for_a_label_to_that_entry():
    entries = [AgentEntry("ppo", "ppo"), AgentEntry("ppo", "ppo@f", {"gamma": 0.9, "n_steps": 64})]
    got = with_params(entries, {"ppo": {"gamma": 0.5}, "ppo@f": {"n_steps": 128}})
    assert got[0].params == {"gamma": 0.5}
    assert got[1].params == {"gamma": 0.5, "n_steps": 128}  # the file, then the name, then the label
    with pytest.raises(ConfigError, match="an agent being run"):
        with_params(entries, {"dqn": {"gamma": 0.5}})


def test_the_leaderboard_refuses_a_bad_param_before_anything_runs_and_records_a_good_one(tmp_path):
    from uavrl.experiments.leaderboard import run_leaderboard

    kw = {"layouts": 1, "sensitivity": False}
    with pytest.raises(ConfigError, match="nosuch"):
        run_leaderboard(
            ["paper-1level"],
            ["tabular_coarse"],
            tmp_path / "a",
            agent_params={"tabular_coarse": {"nosuch": 1}},
            **kw,
        )
    with pytest.raises(ConfigError, match="gamma"):
        run_leaderboard(
            ["paper-1level"],
            ["tabular_coarse"],
            tmp_path / "a",
            agent_params={"tabular_coarse": {"gamma": 7}},
            **kw,
        )
    assert not (tmp_path / "a" / "runs").exists()
    out = run_leaderboard(
        ["paper-1level"],
        ["tabular_coarse"],
        tmp_path / "b",
        agent_params={"tabular_coarse": {"gamma": 0.5}},
        agent_episodes={"tabular_coarse": 1},
        **kw,
    )
    (manifest,) = [json.loads(p.read_text()) for p in (tmp_path / "b" / "runs").rglob("manifest.json")]
    assert manifest["spec"]["params"] == {"gamma": 0.5}
    assert (
        manifest["agent"]["resolved_params"]["gamma"] == 0.5
        and "epsilon" in manifest["agent"]["resolved_params"]
    )
    page = (out["page"] / "leaderboard.md").read_text()
    assert "--agent-param=tabular_coarse.gamma=0.5" in page


def test_the_command_line_takes_agent_params(tmp_path):
    from uavrl.experiments.cli import build_parser

    args = build_parser().parse_args(
        ["leaderboard", "--agent-param", "ppo.gamma=0.5", "--agent-param", "ppo.n_steps=64"]
    )
    from uavrl.experiments.commands.leaderboard import _by_agent

    assert _by_agent(args.agent_param) == {"ppo": {"gamma": 0.5, "n_steps": 64}}


def test_train_takes_agent_at_file_and_agent_params(tmp_path, capsys):
    from uavrl.experiments.cli import main

    own = tmp_path / "coarse.yaml"
    own.write_text("gamma: 0.5\ncell_m: 300.0\n")
    argv = ["train", "--agent", f"tabular_coarse@{own}", "--agent-param", "tabular_coarse.gamma=0.6"]
    argv += ["--episodes", "1", "--eval-episodes", "1", "--out", str(tmp_path / "run"), "--no-summary"]
    assert main(argv) == 0
    spec = json.loads((tmp_path / "run" / "run_spec.json").read_text())
    assert spec["agent"]["name"] == "tabular_coarse"
    assert spec["agent"]["params"] == {"gamma": 0.6, "cell_m": 300.0}  # the option over the file
    capsys.readouterr()
    bad = ["train", "--agent", f"tabular_coarse@{own}", "--agent-param", "ppo.gamma=0.6"]
    assert main([*bad, "--episodes", "1", "--out", str(tmp_path / "b"), "--no-summary"]) == 2
    assert "--agent-param" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_run_takes_agent_params_checked_before_any_run(tmp_path, capsys):
    import yaml
    from uavrl.experiments.cli import main

    exp = {
        "name": "t",
        "output": str(tmp_path / "out"),
        "seeds": [0],
        "budget": {"episodes": 1, "eval_episodes": 1, "eval_every": 0, "checkpoint_every": 0},
        "scenarios": [{"name": "p", "overrides": {"uav.battery_steps": 20}}],
        "agents": ["tabular_coarse", "random_walk"],
    }
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump(exp))
    assert main(["run", str(path), "--agent-param", "tabular_coarse.gamma=7", "--no-summary"]) == 2
    assert "gamma" in capsys.readouterr().err and not (tmp_path / "out").exists()
    assert main(["run", str(path), "--agent-param", "dqn.gamma=0.5", "--no-summary"]) == 2
    assert main(["run", str(path), "--agent-param", "tabular_coarse.gamma=0.5", "--no-summary"]) == 0
    (spec_file,) = (tmp_path / "out").rglob("tabular_coarse/*/run_spec.json")
    assert json.loads(spec_file.read_text())["agent"]["params"] == {"gamma": 0.5}


TUNE = ["tune", "--episodes", "1", "--rungs", "1", "--eval-episodes", "1", "--trials", "1"]


def test_tune_takes_agent_params_for_what_it_does_not_search(tmp_path, capsys):
    from uavrl.experiments.cli import main

    study = tmp_path / "s"
    fixed = ["--agent", "cem_placement", "--agent-param", "cem_placement.act_on=mean"]
    assert main([*TUNE, *fixed, "--study-dir", str(study)]) == 0
    best = read_yaml_mapping(study / "best.yaml", "best")
    assert best["act_on"] == "mean" and "population" in best  # fixed, then the searched ones
    before = sorted((p.name, p.stat().st_mtime_ns) for p in study.iterdir())
    capsys.readouterr()
    other = ["--agent", "cem_placement", "--agent-param", "cem_placement.act_on=best"]
    assert main([*TUNE, *other, "--study-dir", str(study)]) == 2  # a resume with other parameters
    assert "this study's {'act_on': 'mean'}" in capsys.readouterr().err
    assert sorted((p.name, p.stat().st_mtime_ns) for p in study.iterdir()) == before


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--agent-param", "cem_placement.population=30"], "outside cem_placement's search space"),
        (["--agent-param", "cem_placement.act_on=7"], "agents.cem_placement.act_on = 7"),
        (["--agent-param", "cem_placement.nosuch=1"], "agents.cem_placement.nosuch"),
        (["--agent-param", "ppo.gamma=0.5"], "a parameter of the agent tuned"),
    ],
)
def test_tune_refuses_a_bad_agent_param_before_writing_anything(tmp_path, capsys, argv, words):
    from uavrl.experiments.cli import main

    code = main([*TUNE, "--agent", "cem_placement", *argv, "--study-dir", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


def test_tune_takes_a_parameter_file_and_a_named_configuration(tmp_path):
    from uavrl.experiments.cli import main

    own = tmp_path / "service.yaml"
    own.write_text("fitness: service_time\n")
    assert main([*TUNE, "--agent", f"cem_placement@{own}", "--study-dir", str(tmp_path / "a")]) == 0
    assert read_yaml_mapping(tmp_path / "a" / "best.yaml", "best")["fitness"] == "service_time"
    assert main([*TUNE, "--agent", "cem_placement_mean", "--study-dir", str(tmp_path / "b")]) == 0
    assert (tmp_path / "b" / "trials.csv").read_text().count("COMPLETE") == 1


def test_the_agent_param_flag_is_declared_once_for_every_command_that_runs_agents():
    import inspect
    import re

    from uavrl.experiments.commands import common, leaderboard, run, train, tune

    declared = re.compile(r'add_argument\(\s*"--agent-param"')
    for module in (leaderboard, run, train, tune):
        source = inspect.getsource(module)
        assert "agent_param_args(" in source and not declared.search(source), module.__name__
    assert len(declared.findall(inspect.getsource(common))) == 1


def test_a_shipped_study_is_a_named_configuration_once_in_the_configs_folder(tmp_path, monkeypatch):
    from uavrl.agents import registry, variants
    from uavrl.experiments.cli import main

    configs = tmp_path / "configs"
    configs.mkdir()
    ship = configs / "cem_quick.yaml"
    argv = [*TUNE, "--agent", "cem_placement", "--agent-param", "cem_placement.act_on=mean"]
    assert main([*argv, "--study-dir", str(tmp_path / "s"), "--ship", str(ship)]) == 0
    best = read_yaml_mapping(tmp_path / "s" / "best.yaml", "best")
    assert parse_agent(f"cem_placement@{ship}").params == best  # a parameter file anywhere
    monkeypatch.setattr(variants, "CONFIG_DIR", configs)
    variants.shipped.cache_clear()
    try:
        factory = registry.get("cem_quick")
        assert factory.defaults == {**registry.get("cem_placement").defaults, **best}
        assert factory.untuned == "cem_placement"  # the leaderboard pairs the two
    finally:
        variants.shipped.cache_clear()
