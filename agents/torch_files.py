"""The files of a torch learner, written once for the batched learners: a network file (one
state_dict and what it was built for) and a checkpoint folder (``state.pt`` of tensors and
``counters.json``), both written atomically and read with ``weights_only=True`` (no pickles)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_path, atomic_write_text


def save_network(path: str | Path, key: str, state_dict: dict[str, Any], meta: dict[str, Any]) -> None:
    """``{key: state_dict, "meta": meta}`` to ``path`` (``torch.save``, atomically)."""
    with atomic_path(path) as tmp:
        torch.save({key: state_dict, "meta": meta}, tmp)


def load_network(path: str | Path, key: str, meta: dict[str, Any], what: str) -> dict[str, Any]:
    """The state_dict :func:`save_network` wrote under ``key``; a file built for another ``meta``
    is a ConfigError naming ``what`` (e.g. "a ppo_batch actor")."""
    data = torch.load(path, map_location="cpu", weights_only=True)
    if data.get("meta") != meta:
        raise ConfigError("agent file", str(path), f"{what} for {meta}")
    return data[key]


def write_checkpoint(path: str | Path, state: dict[str, Any], counters: dict[str, Any]) -> None:
    """``state`` (tensors) to ``path/state.pt`` and ``counters`` (JSON) to ``path/counters.json``."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    with atomic_path(path / "state.pt") as tmp:
        torch.save(state, tmp)
    atomic_write_text(path / "counters.json", json.dumps(counters))


def read_checkpoint(
    path: str | Path, meta: dict[str, Any], what: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(state, counters)`` that :func:`write_checkpoint` wrote; counters whose ``meta`` differs
    from ``meta`` are a ConfigError naming ``what`` (e.g. "a dqn_batch checkpoint")."""
    path = Path(path)
    state = torch.load(path / "state.pt", map_location="cpu", weights_only=True)
    counters = json.loads((path / "counters.json").read_text())
    if counters.get("meta") != meta:
        raise ConfigError("checkpoint", str(path), f"{what} for {meta}")
    return state, counters
