"""Named configurations of agents: parameter files shipped in ``agents/configs/``.

A file of ``agents/configs/`` whose mapping has a top-level ``variant:`` block registers its stem
as an agent name (:mod:`uavrl.agents.registry`): the agent ``variant.agent`` with the file's
hyperparameters over that agent's defaults, and any key still overridable by the caller. Such a
name is an agent like any other (``uavrl run``, ``train``, ``tune``, ``leaderboard``, a saved run
that names it); a new configuration is a new file, never a subclass.

    variant:
      agent: ppo                 # the registered agent it configures (required)
      summary: "SB3 PPO ..."     # the line 'uavrl agents' prints (required)
      untuned: ppo               # the agent it was tuned from: the leaderboard pairs the two
      tuned_for: generalize-v1   # made for one task: not among the leaderboard's default agents
      params_from: ppo_tuned     # start from another shipped file's hyperparameters
      tuned_config: ppo_tuned    # the file whose header states its study (default: params_from)
    learning_rate: 0.0003        # every other key: a hyperparameter of ``agent``

``untuned``, ``tuned_for`` and ``tuned_config`` default to the agent's own. The same file named
as ``NAME@FILE`` gives its hyperparameters (``params_from`` included) to any agent.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavrl.agents.base import merge_params

from uavrl.core.errors import ConfigError, unknown_key_error
from uavrl.core.safe_yaml import read_mapping

CONFIG_DIR = Path(__file__).parent / "configs"
"""The shipped parameter files (package data of ``uavrl.agents.configs``)."""
VARIANT_KEY = "variant"
"""The block of a parameter file that makes it a named configuration."""
_FIELDS = ("agent", "summary", "untuned", "tuned_for", "params_from", "tuned_config")
_META = ("untuned", "tuned_for", "tuned_config")
_MAX_DEPTH = 8  # params_from chains (a file that names itself is refused before that)


@dataclass(frozen=True)
class Variant:
    """A named configuration read from a shipped file.

    Attributes:
        name: its registry name (the file's stem).
        agent: the registered agent it configures.
        summary: one line for ``uavrl agents``.
        params: its hyperparameters, ``params_from``'s first.
        meta: ``untuned``, ``tuned_for``, ``tuned_config`` where the file (or ``params_from``) sets them.
        source: the file.
    """

    name: str
    agent: str
    summary: str
    params: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)
    source: Path = CONFIG_DIR


def split_file(path: str | Path, what: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """A parameter file's hyperparameters (``params_from`` not resolved) and its ``variant`` block."""
    data = read_mapping(path, what)
    block = data.pop(VARIANT_KEY, None)
    if block is None:
        return data, None
    where = f"{what} {Path(path).name}: {VARIANT_KEY}"
    if not isinstance(block, dict):
        raise ConfigError(where, block, "a mapping with " + ", ".join(_FIELDS))
    for key in block:
        if key not in _FIELDS:
            raise unknown_key_error(where, key, _FIELDS)
    for key in _FIELDS:
        value = block.get(key)
        required = key in ("agent", "summary")
        if (required or value is not None) and not (isinstance(value, str) and value.strip()):
            raise ConfigError(
                f"{where}.{key}", value, "a non-empty string" + ("" if required else " or null")
            )
    return data, block


def read_params(path: str | Path, what: str, _depth: int = 0) -> dict[str, Any]:
    """The hyperparameters of a parameter file: ``params_from``'s, then its own keys over them."""
    params, block = split_file(path, what)
    source = (block or {}).get("params_from")
    if source is None:
        return params
    if _depth >= _MAX_DEPTH or source == Path(path).stem:
        raise ConfigError(
            f"{what} {Path(path).name}: {VARIANT_KEY}.params_from", source, "a chain of files without a loop"
        )
    return {
        **read_params(shipped_file(source, f"{what} {Path(path).name}: params_from"), what, _depth + 1),
        **params,
    }


def shipped_file(stem: str, where: str) -> Path:
    """The shipped file ``stem`` names (ConfigError listing them when there is none)."""
    path = CONFIG_DIR / f"{stem}.yaml"
    if "/" in stem or "\\" in stem or not path.is_file():
        names = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
        raise ConfigError(where, stem, "a YAML file, or a shipped one: " + ", ".join(names))
    return path


@functools.cache
def shipped() -> dict[str, Variant]:
    """Every named configuration of ``agents/configs/``, by name (read once per process)."""
    out = {}
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        what = "shipped parameter file"
        _, block = split_file(path, what)
        if block is None:
            continue
        meta = {k: block[k] for k in _META if k in block}
        if block.get("params_from") is not None:
            meta.setdefault("tuned_config", block["params_from"])
        params = read_params(path, what)
        out[path.stem] = Variant(path.stem, block["agent"], block["summary"].strip(), params, meta, path)
    return out


class Configured:
    """The factory of a named configuration: its agent's factory, with the file's hyperparameters
    under the caller's.

    It answers like the agent's class where the harness asks one (``defaults`` are the file's over
    the agent's; ``untuned``, ``tuned_for`` and ``tuned_config`` the file's where it sets them; any
    other attribute, such as ``track`` or ``param_checks``, the agent's). The hyperparameters are
    checked under the configuration's name (``agents.ppo_tuned.learning_rate``), as is every
    refusal the agent itself raises while it is built.
    """

    def __init__(self, variant: Variant, base: Callable[..., Any]) -> None:
        self.variant = variant
        self.base = base
        self.name = variant.name
        self.__doc__ = variant.summary
        defaults = getattr(base, "defaults", None)
        if not isinstance(defaults, Mapping):
            raise ConfigError(
                f"{VARIANT_KEY}.agent of {variant.source.name}",
                variant.agent,
                "an agent that declares its defaults",
            )
        self.defaults = {**defaults, **variant.params}
        for key, value in variant.meta.items():
            setattr(self, key, value)

    def __getattr__(self, key: str) -> Any:
        if key.startswith("__") or key in ("base", "variant"):  # not set yet (copy, pickle)
            raise AttributeError(key)
        return getattr(self.base, key)

    def __repr__(self) -> str:
        return f"Configured({self.name!r}: {self.variant.agent} with {self.variant.source.name})"

    def __call__(self, simulator: Any, params: Mapping[str, Any] | None = None, seed: int = 0) -> Any:
        """The agent, built with the file's hyperparameters and then ``params``."""
        merge_params(self.name, self.defaults, params, getattr(self.base, "param_checks", None))
        prefix = f"agents.{getattr(self.base, 'name', self.variant.agent)}"
        try:
            return self.base(simulator, {**self.variant.params, **(params or {})}, seed)
        except ConfigError as exc:  # the agent's own checks, named as the caller named it
            if exc.field != prefix and not exc.field.startswith(prefix + "."):
                raise
            raise ConfigError(
                f"agents.{self.name}{exc.field[len(prefix) :]}", exc.value, exc.allowed
            ) from None
