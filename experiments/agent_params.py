"""Agents with parameters from the command line: ``--agent-param AGENT.key=value`` and parameter
files named as ``agent@file``.

``agent@file``: the registered agent ``agent`` with the hyperparameters of a YAML mapping, either a
path (``ppo@my_ppo.yaml``) or a file shipped in ``agents/configs/`` named by its stem
(``ppo@ppo_tuned_generalize``). The run is labelled ``agent@stem``. Parameters are checked by
the agent itself (its defaults' keys and its ``param_checks``) before anything runs.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavrl.agents import variants

from uavrl.core.errors import ConfigError


@dataclass(frozen=True)
class AgentEntry:
    """An agent to run: its registry ``name``, the ``label`` its rows carry, its ``params``."""

    name: str
    label: str
    params: dict[str, Any] = field(default_factory=dict)
    source: str | None = None  # the parameter file, when there is one


def shipped_dir() -> Path:
    """The folder of the parameter files shipped with the package (``agents/configs``)."""
    return variants.CONFIG_DIR


def read_param_file(text: str, where: str) -> tuple[Path, dict[str, Any]]:
    """The file ``text`` names (a path, or the stem of a shipped file) and its hyperparameters (a
    shipped configuration's ``variant`` block left out, its ``params_from`` resolved).

    A path that exists is read as it is (a directory, a binary file, a YAML list, a file that holds
    no hyperparameters: one line each); one that does not is a shipped file's stem, or refused.
    """
    path = Path(text)
    if not os.path.lexists(path):
        if "/" in text or not (variants.CONFIG_DIR / f"{text}.yaml").is_file():
            names = ", ".join(sorted(p.stem for p in variants.CONFIG_DIR.glob("*.yaml")))
            raise ConfigError(
                f"{where} parameter file", text, f"a YAML file (it does not exist), or a shipped one: {names}"
            )
        path = variants.CONFIG_DIR / f"{text}.yaml"
    params = variants.read_params(path, f"{where} parameter file")
    if not params:
        raise ConfigError(
            f"{where} parameter file", str(path), "a YAML mapping of hyperparameters (it holds none)"
        )
    return path, params


def check_schema(name: str, params: Mapping[str, Any], source: str | None = None) -> None:
    """Agent ``name``'s declared checks on ``params`` (its defaults' keys, with a did-you-mean, and
    each value's type and range: ``param_checks``), before a simulator is built or anything is
    written: one line naming ``agents.NAME.KEY``, the value and the range (and ``source``, the
    parameter file, when the value came from one). The agent checks again when it is built."""
    from uavrl.agents import registry
    from uavrl.agents.base import merge_params

    factory = registry.get(name)
    defaults = getattr(factory, "defaults", None)
    if not isinstance(defaults, Mapping):
        return  # a factory that declares nothing: it checks when it is built
    try:
        merge_params(name, defaults, params, getattr(factory, "param_checks", None))
    except ConfigError as exc:
        if source is None:
            raise
        raise ConfigError(f"{exc.field} (in {source})", exc.value, exc.allowed) from None


def parse_agent(text: str, where: str = "--agents") -> AgentEntry:
    """``name`` or ``name@file`` as an :class:`AgentEntry` (the name checked in the registry)."""
    from uavrl.agents import registry

    name, sep, file = text.partition("@")
    registry.get(name)  # an unknown name: one line with a did-you-mean
    if not sep:
        return AgentEntry(name, name)
    if not file:
        raise ConfigError(where, text, "NAME or NAME@FILE (a YAML file of hyperparameters)")
    path, params = read_param_file(file, where)
    check_schema(name, params, str(path))
    return AgentEntry(name, f"{name}@{path.stem}", params, str(path))


def command_name(entry: AgentEntry) -> str:
    """How ``entry`` is named on a command line that must find its file again: its label
    (``name@stem``) for a plain agent or a file shipped in ``agents/configs/``, else
    ``name@PATH`` with the path as it was given (the stem alone names no file elsewhere)."""
    if entry.source is None:
        return entry.label
    path = Path(entry.source)
    shipped = shipped_dir() / f"{path.stem}.yaml"
    if shipped.is_file() and path.resolve() == shipped.resolve():
        return entry.label
    return f"{entry.name}@{entry.source}"


def check_distinct_labels(entries: list[AgentEntry], where: str = "--agents") -> None:
    """Refuse two entries whose rows would carry the same label (two files of one stem for one
    agent, or one agent named twice in two ways): their runs would be pooled into one row."""
    seen: dict[str, str] = {}
    for e in entries:
        given = command_name(e)
        if e.label in seen and seen[e.label] != given:
            raise ConfigError(
                where, f"{seen[e.label]} and {given}", f"agents whose labels differ (both are {e.label})"
            )
        seen[e.label] = given


def params_with_overrides(
    entry: AgentEntry, given: list[str], example: str = "learning_rate=0.0003"
) -> dict[str, Any]:
    """``entry``'s parameters (its file's), then each ``-p KEY=VALUE`` of ``given`` (the value read
    as JSON: numbers, true/false, lists; anything else is a string), checked by the agent's own
    checks before anything trains. A malformed one is refused in one line (``example`` shows the form)."""
    params = dict(entry.params)
    for kv in given:
        key, sep, value = kv.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--param", kv, f"KEY=VALUE, e.g. {example}")
        try:
            params[key] = json.loads(value)
        except json.JSONDecodeError:
            params[key] = value
    check_schema(entry.name, params)
    return params


def parse_agent_param(text: str) -> tuple[str, str, Any]:
    """``AGENT.key=value`` as (agent, key, value), the value read as YAML."""
    from uavrl.core.safe_yaml import load_text

    target, sep, value = text.partition("=")
    agent, dot, key = target.rpartition(".")
    if not sep or not dot or not agent or not key:
        raise ConfigError("--agent-param", text, "AGENT.KEY=VALUE (e.g. ppo.learning_rate=0.0003)")
    parsed = load_text(value, "--agent-param", target)
    if isinstance(parsed, str):  # YAML 1.1 reads 3e-4 as a string; a number was meant
        with contextlib.suppress(ValueError):
            parsed = float(parsed)
    return agent, key, parsed


def with_params(entries: list[AgentEntry], agent_params: dict[str, dict[str, Any]]) -> list[AgentEntry]:
    """``entries`` with ``agent_params`` applied: a key given for a label applies to that entry, one
    given for a registry name to every entry of that agent (after its file). An AGENT that names no
    entry is refused."""
    known = {e.label for e in entries} | {e.name for e in entries}
    for agent in agent_params:
        if agent not in known:
            raise ConfigError("--agent-param", agent, "an agent being run: " + ", ".join(sorted(known)))
    out = []
    for e in entries:
        params = {**e.params, **agent_params.get(e.name, {})}
        if e.label != e.name:
            params.update(agent_params.get(e.label, {}))
        check_schema(e.name, params)
        out.append(AgentEntry(e.name, e.label, params, e.source))
    return out


def check_params(entries: list[AgentEntry], simulator: Any) -> None:
    """Build every entry once on ``simulator``: the agent's own checks refuse a bad parameter
    (one line naming it) before any run starts."""
    from uavrl.agents import registry

    for e in entries:
        if e.params:
            registry.make_barred(e.name, lambda: simulator, dict(e.params), 0)
