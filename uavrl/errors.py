"""Errors raised for bad input.

Every error names what was wrong, the value given and what is allowed, in one line, so that the
command-line interface can print it without a traceback and exit with status 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class UavrlError(Exception):
    """Base class of the errors uavrl raises for bad input (never for its own bugs)."""


class ConfigError(UavrlError, ValueError):
    """A configuration field, command-line argument or file has a value outside its allowed range.

    Args:
        field: dotted name of the field (``channel.rate_threshold_bps``) or argument (``--seeds``).
        value: the value that was given.
        allowed: a short description of what is allowed (``> 0``, ``one of: paper, urban``).
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed; allowed: {allowed}")


class ScenarioFileError(UavrlError, ValueError):
    """A scenario file is missing, truncated or holds arrays of the wrong shape or type."""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """A ``" (did you mean 'x'?)"`` suffix when ``name`` is close to one of ``choices``, else ``""``."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_key_error(field: str, name: str, choices: Iterable[str]) -> ConfigError:
    """The error for an unknown key ``name`` under ``field``, with a did-you-mean hint."""
    choices = sorted(choices)
    where = f"{field}.{name}" if field else name
    return ConfigError(where, name, f"one of: {', '.join(choices)}{did_you_mean(name, choices)}")
