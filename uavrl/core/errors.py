"""Errors raised for bad input, and for runs that could not be completed.

Every error names what was wrong, the value given and what is allowed, in one line, so that the
command-line interface can print it without a traceback: bad input exits with status 2, a run
that failed while running (a write error, a kill signal) with status 1. A value is shown in at
most :data:`MAX_VALUE_CHARS` characters, however large it is. Every error can be pickled, so that
an error raised in a pool worker reaches the parent as itself.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from typing import NoReturn

MAX_VALUE_CHARS = 200
"""The longest text of a value an error message shows (longer ones are cut with ``...``)."""


def short_repr(value: object, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` in at most ``limit`` characters and on one line.

    Containers are shown element by element and cut as soon as the limit is reached, so that a
    value that expands to hundreds of megabytes (a YAML alias bomb) is never formatted whole.
    """
    out = _bounded_repr(value, limit + 1, set())
    out = out.replace("\n", "\\n").replace("\r", "\\r")
    return out if len(out) <= limit else out[: limit - 3] + "..."


def _bounded_repr(value: object, budget: int, seen: set[int]) -> str:
    if isinstance(value, (list, tuple, dict, set, frozenset)):
        if id(value) in seen:
            return "..."
        seen = seen | {id(value)}
        if isinstance(value, dict):
            items: Iterable[object] = value.items()
            opening, closing = "{", "}"
        elif isinstance(value, list):
            items, opening, closing = value, "[", "]"
        elif isinstance(value, tuple):
            items, opening, closing = value, "(", ")"
        else:
            items, opening, closing = sorted(value, key=repr), "{", "}"
        parts: list[str] = []
        used = 1
        for item in items:
            if used >= budget:
                parts.append("...")
                break
            if isinstance(value, dict):
                k, v = item  # type: ignore[misc]
                text = _bounded_repr(k, budget - used, seen) + ": " + _bounded_repr(v, budget - used, seen)
            else:
                text = _bounded_repr(item, budget - used, seen)
            parts.append(text)
            used += len(text) + 2
        return opening + ", ".join(parts) + closing
    if isinstance(value, (str, bytes)) and len(value) > budget:
        return repr(value[:budget]) + "..."
    text = repr(value)
    return text if len(text) <= budget else text[:budget] + "..."


class UavrlError(Exception):
    """Base class of the errors uavrl raises for bad input (never for its own bugs)."""

    exit_status = 2


class ConfigError(UavrlError, ValueError):
    """A configuration field, command-line argument or file has a value outside its allowed range.

    Args:
        field: dotted name of the field (``channel.rate_threshold_bps``) or argument (``--seeds``).
        value: the value that was given (shown in at most 200 characters).
        allowed: a short description of what is allowed (``> 0``, ``one of: paper, urban``).
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {short_repr(value)} is not allowed; allowed: {allowed}")

    def __reduce__(self):  # the message is rebuilt from the three fields
        return (type(self), (self.field, _picklable(self.value), self.allowed))


def _picklable(value: object) -> object:
    import pickle

    try:
        pickle.dumps(value)
    except Exception:
        return short_repr(value)
    return value


class FileError(UavrlError, ValueError):
    """A file (scenario, agent, checkpoint, CSV, JSON, YAML) is missing, truncated or corrupt.

    Args:
        what: what the file is (``agent file``, ``run_spec.json``).
        path: the file.
        problem: what is wrong with it, in a few words.
        allowed: what would be accepted.
    """

    def __init__(self, what: str, path: object, problem: str, allowed: str) -> None:
        self.what, self.path, self.problem, self.allowed = what, str(path), problem, allowed
        super().__init__(f"{what} {short_repr(str(path))}: {problem}; allowed: {allowed}")

    def __reduce__(self):
        return (type(self), (self.what, self.path, self.problem, self.allowed))


class ScenarioFileError(UavrlError, ValueError):
    """A scenario file is missing, truncated or holds arrays of the wrong shape or type."""


class RunError(UavrlError):
    """A run could not be completed (a write failed, the disk is full): exit status 1.

    The run directory keeps its last complete checkpoint and is never marked finished, so
    ``--resume`` continues from there once the cause is fixed.
    """

    exit_status = 1

    def __init__(self, run_dir: object, problem: str) -> None:
        self.run_dir, self.problem = str(run_dir), problem
        super().__init__(f"run {short_repr(self.run_dir)} stopped: {problem}; resume it with --resume")

    def __reduce__(self):
        return (type(self), (self.run_dir, self.problem))


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """A ``" (did you mean 'x'?)"`` suffix when ``name`` is close to one of ``choices``, else ``""``."""
    if not isinstance(name, str) or len(name) > MAX_VALUE_CHARS:
        return ""
    close = difflib.get_close_matches(name, [c for c in choices if isinstance(c, str)], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_key_error(field: str, name: str, choices: Iterable[str]) -> ConfigError:
    """The error for an unknown key ``name`` under ``field``, with a did-you-mean hint."""
    choices = sorted(str(c) for c in choices)
    key = name if isinstance(name, str) else short_repr(name)
    where = f"{field}.{key[:MAX_VALUE_CHARS]}" if field else key[:MAX_VALUE_CHARS]
    return ConfigError(where, name, f"one of: {', '.join(choices)}{did_you_mean(name, choices)}")


def run_module(main: Callable[[], int]) -> NoReturn:
    """Exit with ``main()``'s status, as every ``uavrl`` command does: bad input (any
    :class:`UavrlError`: a config value, a corrupt file) exits with its status (2) and one line on
    stderr naming the field, a failed read or write (a full or read-only disk) with 1 and one line, never a
    traceback. For the ``python -m`` entry points of study modules."""
    import sys

    try:
        raise SystemExit(main())
    except UavrlError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        raise SystemExit(exc.exit_status) from None
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"error: {exc.strerror or exc}{where}", file=sys.stderr)
        raise SystemExit(1) from None
