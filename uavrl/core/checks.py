"""The checks of configuration fields and agent hyperparameters: each one value's kind and range,
and a one-line :class:`~uavrl.core.errors.ConfigError` naming the field, the value and what is
allowed (:func:`check_fields` for a mapping of them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uavrl.core.errors import ConfigError, did_you_mean, unknown_key_error


@dataclass(frozen=True)
class Number:
    """A real number (or integer when ``integer``) in a range; ``None`` allowed when ``optional``."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    optional: bool = False

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        kind = "an integer" if self.integer else "a finite number"
        parts = []
        if self.low > -math.inf:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high < math.inf:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        text = kind + (" " + " and ".join(parts) if parts else "")
        return text + (", or null" if self.optional else "")

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if value is None and self.optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(name, value, self.describe())
        if self.integer:
            if isinstance(value, float):
                if not value.is_integer():
                    raise ConfigError(name, value, self.describe())
                value = int(value)
        else:
            try:
                value = float(value)
            except OverflowError:  # an integer beyond any float (YAML reads 1 followed by 400 zeros)
                raise ConfigError(name, value, self.describe()) from None
        if isinstance(value, float) and not math.isfinite(value):  # an int is finite (may not fit a float)
            raise ConfigError(name, value, self.describe())
        too_low = value <= self.low if self.low_open else value < self.low
        too_high = value >= self.high if self.high_open else value > self.high
        if too_low or too_high:
            raise ConfigError(name, value, self.describe())
        return value


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of strings."""

    options: tuple[str, ...]

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        return "one of: " + ", ".join(self.options)

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if value not in self.options:
            hint = did_you_mean(value, self.options) if isinstance(value, str) else ""
            raise ConfigError(name, value, self.describe() + hint)
        return value


@dataclass(frozen=True)
class Flag:
    """A boolean."""

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        return "true or false"

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if not isinstance(value, bool):
            raise ConfigError(name, value, self.describe())
        return value


@dataclass(frozen=True)
class BinaryVector:
    """A non-empty sequence of 0/1 integers (TBS working states)."""

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        return "a non-empty list of 0 (crashed) and 1 (working)"

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ConfigError(name, value, self.describe())
        items = list(value)
        if not items or any(isinstance(v, bool) or v not in (0, 1) for v in items):
            raise ConfigError(name, value, self.describe())
        return tuple(int(v) for v in items)


@dataclass(frozen=True)
class NumberVector:
    """A sequence (possibly empty) of numbers, each checked by ``item``."""

    item: Number

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        return f"a list of numbers, each {self.item.describe()}"

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ConfigError(name, value, self.describe())
        items = list(value)
        try:
            return tuple(self.item.check(name, v) for v in items)
        except ConfigError:
            raise ConfigError(name, items, self.describe()) from None


@dataclass(frozen=True)
class ListOf:
    """A list of ``min_len`` to ``max_len`` items, each checked by ``item`` (network widths)."""

    item: Any
    min_len: int = 0
    max_len: int = 64

    def describe(self) -> str:
        """What the check allows (the error's "allowed" text)."""
        return f"a list of {self.min_len} to {self.max_len} items, each {self.item.describe()}"

    def check(self, name: str, value: Any) -> Any:
        """``value`` as the field holds it, or a ConfigError naming ``name``, the value and the range."""
        if isinstance(value, (str, bytes, dict)) or not isinstance(value, (list, tuple)):
            raise ConfigError(name, value, self.describe())
        if not self.min_len <= len(value) <= self.max_len:
            raise ConfigError(name, value, self.describe())
        return [self.item.check(f"{name}[{k}]", v) for k, v in enumerate(value)]


def check_fields(where: str, checks: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with every key checked by its entry of ``checks`` (Number, Choice, Flag, ListOf).

    Raises ConfigError naming ``where.key`` for an unknown key (with a did-you-mean) or a value
    outside its range. The agents' hyperparameters and the config's fields share this mechanism.
    """
    out = {}
    for key, value in values.items():
        if key not in checks:
            raise unknown_key_error(where, key, checks)
        out[key] = checks[key].check(f"{where}.{key}", value)
    return out


POSITIVE = Number(low=0.0, low_open=True)
"""A number > 0."""
NONNEGATIVE = Number(low=0.0)
"""A number >= 0."""
