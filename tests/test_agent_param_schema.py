"""Every hyperparameter of every registered agent, given a hostile value, is refused in one line.

The cases are generated from what the agents declare (``defaults`` and ``param_checks``: Number,
Choice, Flag, ListOf, DeviceName), so a new agent, a new configuration file or a new
hyperparameter is covered without an edit here, and a new kind of check fails
:func:`test_every_declared_check_has_hostile_values` until it gets its hostile values.

Two levels:

- the whole matrix (every agent x every hyperparameter x every hostile kind, through
  ``--agent-param`` and through a parameter file) through the functions the command line calls to
  read them, each refused with the field, the value and the allowed range;
- through the real command line (``uavrl train``, and ``leaderboard``/``run``/``tune`` for a
  share): every (agent, hyperparameter) once per route, the hostile kind rotating, plus the
  unknown key, another agent's key and every kind of broken parameter file for every agent: exit
  status 2, one line, no traceback, and no file of the output directory changed.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
import yaml
from refusals import refused
from uavrl.agents import registry
from uavrl.agents.devices import DeviceName
from uavrl.experiments.agent_params import parse_agent, parse_agent_param
from uavrl.experiments.spec import parse_agent as parse_agent_spec

from uavrl.core.config import Choice, Flag, ListOf, Number
from uavrl.core.errors import ConfigError, short_repr

AGENTS = registry.available()
HUGE = "1" + "0" * 400  # YAML reads an integer beyond any float


def schema(name: str) -> tuple[dict, dict]:
    factory = registry.get(name)
    return dict(getattr(factory, "defaults", {}) or {}), dict(getattr(factory, "param_checks", {}) or {})


def _below(n: Number) -> list[tuple[str, str]]:
    if n.low == -math.inf:
        return []
    low = int(n.low) if n.integer and float(n.low).is_integer() else n.low
    out = [("below", repr(low) if n.low_open else repr(low - 1))]
    for kind, value in (("negative", -1), ("zero", 0)):
        if value < n.low or (n.low_open and value == n.low):
            out.append((kind, repr(value)))
    return out


def hostile(check: object) -> list[tuple[str, str, object]]:
    """(kind, YAML text, the check that must refuse it) for every hostile value of ``check``."""
    if isinstance(check, Number):
        cases = [("text", "abc"), ("list", "[1]"), ("bool", "true"), ("nan", ".nan"), ("inf", ".inf")]
        cases += [("-inf", "-.inf"), *_below(check)]
        if check.high < math.inf:
            cases += [("above", repr(check.high * 2 + 1)), ("huge", HUGE)]
        elif not check.integer:
            cases.append(("huge", HUGE))
        if check.integer:
            cases.append(("fraction", repr(max(check.low, 0) + 0.5)))
        if not check.optional:
            cases.append(("null", "null"))
        return [(k, v, check) for k, v in cases]
    if isinstance(check, Choice):
        return [("unknown choice", "no-such-option", check), ("number", "7", check), ("list", "[a]", check)]
    if isinstance(check, Flag):
        return [("text", "maybe", check), ("number", "2", check), ("null", "null", check)]
    if isinstance(check, DeviceName):
        return [("text", "gpu", check), ("number", "7", check), ("bad index", "cuda:x", check)]
    if isinstance(check, ListOf):
        cases = [("text", "abc", check), ("mapping", "{a: 1}", check)]
        cases.append(("too long", "[" + ", ".join(["1"] * (check.max_len + 1)) + "]", check))
        if check.min_len > 0:
            cases.append(("empty", "[]", check))
        kind, text, inner = hostile(check.item)[0]
        cases.append((f"item {kind}", f"[{text}]", inner))
        return cases
    raise AssertionError(f"no hostile values for a check of kind {type(check).__name__}: add them here")


def matrix() -> list[tuple[str, str, str, str, object]]:
    """(agent, key, kind, YAML text, refusing check) for every declared hyperparameter."""
    out = []
    for name in AGENTS:
        defaults, checks = schema(name)
        for key in defaults:
            for kind, text, check in hostile(checks[key]):
                out.append((name, key, kind, text, check))
    return out


MATRIX = matrix()


def expected_field(name: str, key: str, kind: str) -> str:
    return f"agents.{name}.{key}" + ("[0]" if kind.startswith("item ") else "")


def assert_names_it(err: ConfigError, name: str, key: str, kind: str, text: str, check: object) -> None:
    """One line: the field, the value given (as the check read it) and the allowed range."""
    line = str(err)
    assert "\n" not in line, line
    assert f"{expected_field(name, key, kind)}" in line and " = " in line, (kind, text, line)
    assert "allowed: " + check.describe() in line, (kind, text, line)  # type: ignore[attr-defined]
    value = int(HUGE) if text == HUGE else yaml.safe_load(text)
    if kind.startswith("item "):
        value = value[0]
    shown = [short_repr(value)[:40]]
    if isinstance(value, int) and abs(value) < 1e300:
        shown.append(short_repr(float(value)))  # a real number is shown as the float it was read as
    assert any(s in line for s in shown), (shown, line)


def test_every_registered_agent_declares_a_check_for_every_hyperparameter():
    missing = {}
    for name in AGENTS:
        defaults, checks = schema(name)
        if set(defaults) - set(checks):
            missing[name] = sorted(set(defaults) - set(checks))
    assert not missing, missing


def test_every_declared_check_has_hostile_values():
    kinds = {type(c).__name__ for n in AGENTS for c in schema(n)[1].values()}
    assert kinds <= {"Number", "Choice", "Flag", "ListOf", "DeviceName"}, kinds
    assert len(MATRIX) > 1000  # every agent's every hyperparameter, several kinds each


def test_the_whole_matrix_through_agent_param_is_refused_naming_field_value_and_range():
    for name, key, kind, text, check in MATRIX:
        agent, got_key, value = parse_agent_param(f"{name}.{key}={text}")  # the CLI's type function
        assert (agent, got_key) == (name, key)
        with pytest.raises(ConfigError) as info:
            parse_agent_spec({"name": name, "params": {key: value}}, "--agent")  # what train reads
        assert_names_it(info.value, name, key, kind, text, check)


def test_the_whole_matrix_through_a_parameter_file_is_refused_naming_field_value_and_range(tmp_path):
    for i, (name, key, kind, text, check) in enumerate(MATRIX):
        path = tmp_path / f"p{i}.yaml"
        path.write_text(f"{key}: {text}\n")
        with pytest.raises(ConfigError) as info:
            parse_agent(f"{name}@{path}", "--agent")
        assert_names_it(info.value, name, key, kind, text, check)
        assert str(path) in str(info.value)  # and says which file


def another_agents_key(name: str) -> str:
    own = set(schema(name)[0])
    for other in AGENTS:
        for key in schema(other)[0]:
            if key not in own:
                return key
    raise AssertionError("every agent has every key")


# ----------------------------------------------------------------------------- the command line
TRAIN = ["train", "--episodes", "1", "--eval-episodes", "1", "-o", "uav.battery_steps=5"]
BAD_FILES = {
    "missing": None,
    "directory": "DIR",
    "empty": "",
    "comments only": "# nothing\n",
    "invalid yaml": "gamma: [1\n",
    "a list": "- gamma\n- 0.5\n",
    "a scalar": "gamma\n",
    "binary": b"\x00\xff\xfe\x89PNG\r\n",
    "duplicate key": "gamma: 0.5\ngamma: 0.6\n",
}
FILE_WORDS = {
    "missing": "does not exist",
    "directory": "directory",
    "empty": "holds none",
    "comments only": "holds none",
    "invalid yaml": "valid YAML",
    "a list": "mapping",
    "a scalar": "mapping",
    "binary": "UTF-8",
    "duplicate key": "duplicate key",
}


@pytest.fixture(scope="module")
def d(tmp_path_factory) -> Path:
    """An output folder that already holds files (a finished run's, a leaderboard's), and the
    broken parameter files."""
    d = tmp_path_factory.mktemp("schema")
    (d / "runs" / "old").mkdir(parents=True)
    (d / "runs" / "old" / "episodes.csv").write_text("episode\n1\n")
    (d / "lb").mkdir()
    (d / "lb" / "sweep.json").write_text("{}\n")
    files = d / "files"
    files.mkdir()
    for kind, text in BAD_FILES.items():
        path = files / f"{kind.replace(' ', '_')}.yaml"
        if text == "DIR":
            path.mkdir()
        elif isinstance(text, bytes):
            path.write_bytes(text)
        elif text is not None:
            path.write_text(text)
    return d


def refused_here(d: Path, capsys, argv: list[str], *words: str) -> str:
    """Refused in one line, with nothing of ``d`` changed and no run directory begun."""
    err = refused(capsys, [a.replace("{d}", str(d)) for a in argv], *words, root=d)
    assert len(err.strip().splitlines()) == 1, err
    assert not os.path.exists(d / "new")
    return err


def rotating() -> list:
    """Every (agent, hyperparameter) once, the hostile kind taking turns across them."""
    out = []
    for i, (name, key) in enumerate(sorted({(m[0], m[1]) for m in MATRIX})):
        kinds = [m for m in MATRIX if m[0] == name and m[1] == key]
        out.append(pytest.param(*kinds[i % len(kinds)], id=f"{name}.{key}={kinds[i % len(kinds)][3][:20]}"))
    return out


ROTATING = rotating()


@pytest.mark.parametrize(("name", "key", "kind", "text", "check"), ROTATING)
def test_train_refuses_every_hyperparameter_through_agent_param(d, capsys, name, key, kind, text, check):
    argv = [*TRAIN, "--agent", name, "--agent-param", f"{name}.{key}={text}", "--out", "{d}/new/x"]
    refused_here(d, capsys, argv, expected_field(name, key, kind), "allowed: " + check.describe())


@pytest.mark.parametrize(("name", "key", "kind", "text", "check"), ROTATING)
def test_train_refuses_every_hyperparameter_through_a_file(d, tmp_path, capsys, name, key, kind, text, check):
    path = tmp_path / "p.yaml"
    path.write_text(f"{key}: {text}\n")
    argv = [*TRAIN, "--agent", f"{name}@{path}", "--out", "{d}/new/x"]
    refused_here(d, capsys, argv, expected_field(name, key, kind), "allowed: " + check.describe(), str(path))


@pytest.mark.parametrize("name", AGENTS)
def test_an_unknown_key_and_another_agents_key_are_refused_by_every_agent(d, tmp_path, capsys, name):
    for key in ("no_such_key", another_agents_key(name)):
        argv = [*TRAIN, "--agent", name, "--agent-param", f"{name}.{key}=1", "--out", "{d}/new/x"]
        refused_here(d, capsys, argv, f"agents.{name}.{key}", "one of:" if schema(name)[0] else "")
        path = tmp_path / "p.yaml"
        path.write_text(f"{key}: 1\n")
        argv = [*TRAIN, "--agent", f"{name}@{path}", "--out", "{d}/new/x"]
        refused_here(d, capsys, argv, f"agents.{name}.{key}")


@pytest.mark.parametrize("name", AGENTS)
def test_every_kind_of_broken_parameter_file_is_refused_for_every_agent(d, capsys, name):
    for kind in BAD_FILES:
        path = d / "files" / f"{kind.replace(' ', '_')}.yaml"
        argv = [*TRAIN, "--agent", f"{name}@{path}", "--out", "{d}/new/x"]
        refused_here(d, capsys, argv, FILE_WORDS[kind], str(path) if kind != "missing" else path.name)


@pytest.mark.parametrize("name", AGENTS)
def test_the_other_commands_refuse_the_same_way(d, capsys, name):
    """leaderboard (with files already in its --out), run and tune read the same flag."""
    defaults, checks = schema(name)
    if not defaults:
        pytest.skip(f"{name} has no hyperparameters")  # its unknown keys: the test above
    key = sorted(defaults)[len(name) % len(defaults)]
    kind, text, check = hostile(checks[key])[len(key) % len(hostile(checks[key]))]
    words = (expected_field(name, key, kind), "allowed: " + check.describe())
    flag = ["--agent-param", f"{name}.{key}={text}"]
    lb = ["leaderboard", "--tasks", "paper-1level", "--agents", name, "--layouts", "1", "--no-sensitivity"]
    refused_here(d, capsys, [*lb, *flag, "--out", "{d}/lb"], *words)
    experiment = d / "files" / f"exp-{name}.yaml"
    if not experiment.exists():
        experiment.write_text(
            f"name: e\noutput: {d / 'new' / 'e'}\nseeds: [0]\nbudget: {{episodes: 1, eval_episodes: 1}}\n"
            f"scenarios: [{{name: p, overrides: {{uav.battery_steps: 5}}}}]\nagents: [{name}]\n"
        )
    refused_here(d, capsys, ["run", str(experiment), *flag, "--no-summary"], *words)
    from uavrl.experiments.tune import SEARCH_SPACES, search_space

    try:
        searched = search_space(name)
    except ConfigError:
        return  # not tunable: refused by --agent, the flag's check is not reached
    assert searched in SEARCH_SPACES.values()
    tune = ["tune", "--agent", name, "--episodes", "1", "--rungs", "1", "--study-dir", "{d}/new/s"]
    refused_here(d, capsys, [*tune, *flag], *words)
