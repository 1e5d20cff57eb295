"""The files of a torch learner, written once for the batched learners: a network file (one
state_dict and what it was built for) and a checkpoint folder (``state.pt`` of tensors and
``counters.json``), both written atomically and read with ``weights_only=True`` (no pickles)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from uavrl.core.errors import ConfigError, FileError, short_repr
from uavrl.core.io import atomic_dir, atomic_path
from uavrl.core.loaders import check_count, read_torch


def save_network(path: str | Path, key: str, state_dict: dict[str, Any], meta: dict[str, Any]) -> None:
    """``{key: state_dict, "meta": meta}`` to ``path`` (``torch.save``, atomically)."""
    with atomic_path(path) as tmp:
        torch.save({key: state_dict, "meta": meta}, tmp)


def load_network(path: str | Path, key: str, meta: dict[str, Any], what: str) -> dict[str, Any]:
    """The state_dict :func:`save_network` wrote under ``key``; a file built for another ``meta``
    is a ConfigError naming ``what`` (e.g. "a ppo_batch actor"); an empty, truncated or foreign
    file a FileError."""
    data = read_torch(path, "agent file")
    if not isinstance(data, dict) or key not in data:
        raise FileError("agent file", path, f"it holds no {key!r} network", f"{what} written by its save")
    if data.get("meta") != meta:
        raise ConfigError("agent file", str(path), f"{what} for {meta}")
    return data[key]


def write_checkpoint(path: str | Path, state: dict[str, Any], counters: dict[str, Any]) -> None:
    """``state`` (tensors) to ``path/state.pt`` and ``counters`` (JSON) to ``path/counters.json``,
    as one unit (:func:`~uavrl.core.io.atomic_dir`): a kill while they are written leaves the
    folder's old pair, never a new ``state.pt`` beside old counters or the reverse."""
    with atomic_dir(path) as tmp:
        torch.save(state, tmp / "state.pt")
        (tmp / "counters.json").write_text(json.dumps(counters), encoding="utf-8")


def read_checkpoint(
    path: str | Path, meta: dict[str, Any], what: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(state, counters)`` that :func:`write_checkpoint` wrote; counters whose ``meta`` differs
    from ``meta`` are a ConfigError naming ``what`` (e.g. "a dqn_batch checkpoint")."""
    path = Path(path)
    state = read_torch(path / "state.pt", "checkpoint file")
    try:
        counters = json.loads((path / "counters.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        where, problem = path / "counters.json", f"unreadable ({type(exc).__name__})"
        raise FileError("checkpoint file", where, problem, "what the checkpoint wrote") from None
    if not isinstance(state, dict) or not isinstance(counters, dict):
        raise FileError("checkpoint", path, "not a mapping of tensors and counters", what)
    if counters.get("meta") != meta:
        raise ConfigError("checkpoint", str(path), f"{what} for {meta}")
    return state, counters


def checked_counts(counters: dict[str, Any], keys: tuple[str, ...], where: str | Path) -> dict[str, int]:
    """The learner's own counters ``keys`` of a checkpoint's ``counters``: each a non-negative
    integer, else a FileError naming the field (a missing one is its ``None``)."""
    return {k: check_count(counters.get(k), where, "checkpoint file", k) for k in keys}


def checked_tensor(
    state: dict[str, Any],
    key: str,
    shape: tuple[int, ...],
    where: str | Path,
    dtype: torch.dtype = torch.float32,
    bounds: tuple[float, float] | None = None,
) -> torch.Tensor:
    """``state[key]`` when it is a ``dtype`` tensor of exactly ``shape`` (no broadcasting) whose
    values are finite and within ``bounds`` (inclusive), else a FileError naming the field: a
    damaged checkpoint is refused when it is read, not steps later in the middle of training."""
    value = state.get(key)
    if not isinstance(value, torch.Tensor) or value.dtype != dtype or tuple(value.shape) != tuple(shape):
        held = (
            f"a {value.dtype} tensor of shape {tuple(value.shape)}"
            if isinstance(value, torch.Tensor)
            else short_repr(value, 40)
        )
        expected = f"a {dtype} tensor of shape {tuple(shape)}"
        raise FileError("checkpoint file", where, f"{key} = {held}", expected)
    if value.is_floating_point() and not bool(torch.isfinite(value).all()):
        raise FileError("checkpoint file", where, f"{key} holds NaN or infinity", "finite values")
    if bounds is not None and value.numel():
        low, high = float(value.min()), float(value.max())
        if low < bounds[0] or high > bounds[1]:
            raise FileError(
                "checkpoint file",
                where,
                f"{key} spans [{low:g}, {high:g}]",
                f"values within [{bounds[0]:g}, {bounds[1]:g}]",
            )
    return value
