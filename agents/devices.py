"""Where torch agents compute: ``--device {cpu,cuda,auto}`` and ``--torch-threads N``.

The harness resolves both in the process that runs the agent (a pool worker or a Ray task, where
the GPU is) before the agent is built:

- ``torch_threads`` (when given) is applied with ``torch.set_num_threads`` for every agent,
  built-in or custom. When it is not given, a run in the calling process keeps torch's default
  (one thread per core) and a run in a pool worker uses 1 thread, so that ``--jobs`` runs share the
  cores side by side instead of oversubscribing them.
- ``device``: ``auto`` is ``cuda`` when ``torch.cuda.is_available()``, else ``cpu``; asking for
  ``cuda`` on a machine without one is a one-line error. An agent whose ``defaults`` declare a
  ``device`` key (the SB3 agents do; a custom agent may) receives the resolved device in its
  ``params`` unless the run's own params set one.

Both, resolved, are written to the run's ``run.json`` (``device``, ``torch_threads``,
``cuda_device_name`` where a GPU is used).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from uavrl.core.errors import ConfigError

DEVICES = ("cpu", "cuda", "auto")


def check_device(device: str) -> str:
    """``device`` if it is one of :data:`DEVICES` (or ``cuda:K``), else a ConfigError."""
    if device in DEVICES or (isinstance(device, str) and device.startswith("cuda:") and device[5:].isdigit()):
        return device
    raise ConfigError("--device", device, "one of: cpu, cuda, cuda:K, auto")


class DeviceName:
    """The check of an agent's ``device`` hyperparameter (the shape of :data:`uavrl.core.config`'s
    checks): ``cpu``, ``cuda`` or ``cuda:K``, and ``auto`` where ``auto`` is true. Whether this
    machine has the device is asked when the agent is built, not here."""

    def __init__(self, auto: bool = False) -> None:
        self.auto = auto

    def describe(self) -> str:
        return "'cpu', 'cuda', 'cuda:<index>'" + (" or 'auto'" if self.auto else "")

    def check(self, name: str, value: Any) -> Any:
        ok = isinstance(value, str) and (
            value in ("cpu", "cuda")
            or (self.auto and value == "auto")
            or (value[:5] == "cuda:" and value[5:].isdigit())
        )
        if not ok:
            raise ConfigError(name, value, self.describe())
        return value


def resolve_device(device: str) -> str:
    """The torch device a run uses: ``auto`` -> ``cuda`` or ``cpu``; ``cuda`` checked to exist."""
    import torch

    device = check_device(device)
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ConfigError(
                "--device", device, "cpu or auto on this machine (torch.cuda.is_available() is False)"
            )
        index = int(device[5:]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise ConfigError("--device", device, f"cuda:0..cuda:{torch.cuda.device_count() - 1}")
    return device


def apply_torch(device: str = "cpu", torch_threads: int | None = None) -> dict[str, Any]:
    """Set torch's thread count (when given) and resolve the device; returns the run metadata."""
    import torch

    if torch_threads is not None:
        if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
            raise ConfigError("--torch-threads", torch_threads, "an integer >= 1")
        torch.set_num_threads(torch_threads)
    resolved = resolve_device(device)
    meta: dict[str, Any] = {"device": resolved, "torch_threads": torch.get_num_threads()}
    if resolved.startswith("cuda"):
        meta["cuda_device_name"] = torch.cuda.get_device_name(torch.device(resolved))
    return meta


def agent_params(
    factory: Any, params: Mapping[str, Any], device: str, torch_threads: int | None = None
) -> dict[str, Any]:
    """``params`` with the run's ``device`` (and ``torch_threads``, when given) added, each when the
    agent's ``defaults`` declare the key and the run's own params do not set it."""
    out = dict(params)
    defaults = getattr(factory, "defaults", None)
    if not isinstance(defaults, Mapping):
        return out
    if "device" in defaults and "device" not in out:
        out["device"] = device
    if torch_threads is not None and "torch_threads" in defaults and "torch_threads" not in out:
        out["torch_threads"] = torch_threads
    return out
