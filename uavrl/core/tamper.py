"""A tripwire over the harness's own code while a learning-track agent runs: a replaced method of
the engine's classes, a rebound function of a project module, builtins or numpy, or a thread the
agent leaves running, refuses the run.

The training world lives in a frame the agent cannot reach (:mod:`uavrl.agents.env_view`), but the
world's frame runs the project's code: a learning-track agent that replaces ``Simulator.reset``,
``uavrl.engine.observation.observe`` or ``builtins.getattr`` with its own function is handed the
world the next time the world calls it. Python cannot forbid that in one process; what the harness
can do is notice it. :func:`arm` takes, before the agent's code first runs, the identity of every
attribute of every loaded ``uavrl`` module and of every class defined in one (and of ``builtins``
and ``numpy``'s top level), every function's code, defaults and closure cells there, the threads
alive and the garbage collector's debug flags (``gc.DEBUG_SAVEALL`` would keep what it frees);
:meth:`Tripwire.check`, after each of the agent's calls (its construction, each collect step
of training, ``act`` and ``reset_episode``, ``save``, ``checkpoint``, ``restore``), compares them
and raises :class:`TamperError` naming the first attribute that changed, or the thread left running.

The comparison is of identities only (``is``), a Python loop over the snapshot: about a millisecond
for the whole project, paid per collect step (a rollout and its update), not per step or per UAV.

What it cannot see (docs/tracks.md): a patch undone before the call returns (the world was handed
over meanwhile, if it called the patch in between); a change inside an object an attribute holds
(a dict's entries, a list's items) other than the closure cells it compares; third-party code other
than numpy's top level (scipy, scikit-learn, numba, torch); anything done through ``ctypes``; and a
patch of the tripwire's own callers made before the check runs (an agent that first disables the
check, in the same call, is not detected: this is a tripwire for a plain patch, not a proof).
"""

from __future__ import annotations

import builtins
import gc
import sys
import threading
import types
from operator import attrgetter, is_
from typing import Any

from uavrl.core.guard import SealError

WATCHED_THIRD_PARTY = ("builtins", "numpy")
"""Modules outside the project whose top-level names the world's code calls with world objects."""
ALLOWED_THREADS = ("tensorboard.summary.writer.event_file_writer._AsyncWriterThread",)
"""Thread classes (``module.qualname``, the exact class) that may keep running after an agent's
call: TensorBoard's event writer, which the agents' and the harness's own log writers start."""


class TamperError(SealError):
    """The harness's code was changed, or a thread left running, while a learning-track agent ran."""


def _watched_modules() -> list[tuple[str, types.ModuleType]]:
    out = []
    for name, module in list(sys.modules.items()):
        if not isinstance(module, types.ModuleType):
            continue
        if name == "uavrl" or name.startswith("uavrl.") or name in WATCHED_THIRD_PARTY:
            out.append((name, module))
    return out


def _functions_of(value: Any) -> list[types.FunctionType]:
    """The Python functions a class attribute or module global stands for."""
    if isinstance(value, (staticmethod, classmethod)):
        value = value.__func__
    if isinstance(value, property):
        return [f for f in (value.fget, value.fset, value.fdel) if isinstance(f, types.FunctionType)]
    return [value] if isinstance(value, types.FunctionType) else []


class Tripwire:
    """The snapshot :func:`arm` takes; :meth:`check` compares the process with it."""

    __slots__ = ("_spaces", "_functions", "_cells", "_modules", "_threads", "_builtin_names", "_gc")

    def __init__(self) -> None:
        spaces: list[tuple[str, Any, tuple[str, ...], tuple[Any, ...]]] = []  # (where, dict, keys, values)
        functions: dict[int, tuple[str, types.FunctionType]] = {}
        modules: list[tuple[str, types.ModuleType, int]] = []
        seen_classes: set[int] = set()
        for name, module in _watched_modules():
            ns = vars(module)
            items = list(ns.items())
            spaces.append((name, ns, tuple(k for k, _ in items), tuple(v for _, v in items)))
            modules.append((name, module, len(ns)))
            if name in WATCHED_THIRD_PARTY:
                continue
            for key, value in items:
                for f in _functions_of(value):
                    functions.setdefault(id(f), (f"{name}.{key}", f))
                if not isinstance(value, type) or id(value) in seen_classes:
                    continue
                if not str(getattr(value, "__module__", "")).startswith("uavrl"):
                    continue
                seen_classes.add(id(value))
                where = f"{value.__module__}.{value.__qualname__}"
                members = list(value.__dict__.items())  # the class's own attributes
                spaces.append(
                    (where, value.__dict__, tuple(k for k, _ in members), tuple(v for _, v in members))
                )
                for attr, member in members:
                    for f in _functions_of(member):
                        functions.setdefault(id(f), (f"{where}.{attr}", f))
        funcs = tuple(f for _, f in functions.values())
        self._spaces = tuple(spaces)
        self._functions = (
            tuple(w for w, _ in functions.values()),
            funcs,
            tuple(map(_CODE, funcs)),
            tuple(map(_DEFAULTS, funcs)),
            tuple(map(_KWDEFAULTS, funcs)),
        )
        cells = [(w, c) for w, f in functions.values() for c in f.__closure__ or () if _filled(c)]
        self._cells = (
            tuple(w for w, _ in cells),
            tuple(c for _, c in cells),
            tuple(c.cell_contents for _, c in cells),
        )
        self._modules = tuple(modules)
        self._threads = frozenset(t.ident for t in threading.enumerate())
        self._builtin_names = frozenset(vars(builtins))
        # the collector's debug flags: gc.DEBUG_SAVEALL (no audit event) keeps every object the
        # collector frees in gc.garbage, where the agent could read a world the harness dropped
        self._gc = gc.get_debug()

    def check(self, after: str) -> None:
        """Raise :class:`TamperError` (one line naming what changed and ``after`` which call) when
        anything the snapshot holds was replaced, or a thread the agent started still runs.

        Identities only, compared by ``map(operator.is_, ...)`` (no Python loop over the snapshot
        unless something changed, to name it)."""
        for where, ns, keys, values in self._spaces:
            now = tuple(map(ns.get, keys))
            if not all(map(is_, now, values)):
                key = next(k for k, a, b in zip(keys, now, values) if a is not b)
                raise TamperError(
                    f"{where}.{key} was replaced during {after}: the run is refused (docs/tracks.md)"
                )
        wheres, funcs, codes, defaults, kwdefaults = self._functions
        for getter, was, what in (
            (_CODE, codes, "code"),
            (_DEFAULTS, defaults, "defaults"),
            (_KWDEFAULTS, kwdefaults, "defaults"),
        ):
            now = tuple(map(getter, funcs))
            if not all(map(is_, now, was)):
                where = next(w for w, a, b in zip(wheres, now, was) if a is not b)
                raise TamperError(f"{where}'s {what} was replaced during {after}: the run is refused")
        wheres, cells, contents = self._cells
        try:
            now = tuple(map(_CONTENTS, cells))
        except ValueError:  # a cell emptied
            now = tuple(c.cell_contents if _filled(c) else _EMPTY for c in cells)
        if not all(map(is_, now, contents)):
            where = next(w for w, a, b in zip(wheres, now, contents) if a is not b)
            raise TamperError(f"{where}'s closure was changed during {after}: the run is refused")
        for name, module, size in self._modules:
            if sys.modules.get(name) is not module:
                raise TamperError(f"sys.modules[{name!r}] was replaced during {after}: the run is refused")
            ns = vars(module)
            if len(ns) != size and name not in WATCHED_THIRD_PARTY:  # a new global: shadowing a builtin?
                shadow = sorted(self._builtin_names.intersection(ns).difference(_DUNDER))
                if shadow:
                    raise TamperError(
                        f"{name}.{shadow[0]} (shadowing the builtin) was added during {after}: "
                        "the run is refused"
                    )
        if gc.get_debug() != self._gc:
            raise TamperError(
                f"the garbage collector's debug flags were changed during {after} (gc.get_debug() "
                f"{self._gc} -> {gc.get_debug()}): the run is refused"
            )
        for t in threading.enumerate():
            if t.ident in self._threads or not t.is_alive():
                continue
            kind = f"{type(t).__module__}.{type(t).__qualname__}"
            if kind in ALLOWED_THREADS:
                continue
            raise TamperError(
                f"thread {t.name!r} ({kind}) is still running after {after}: a learning-track agent "
                "leaves no thread running between the harness's calls; the run is refused"
            )


_CODE = attrgetter("__code__")
_DEFAULTS = attrgetter("__defaults__")
_KWDEFAULTS = attrgetter("__kwdefaults__")
_CONTENTS = attrgetter("cell_contents")
_MISSING = object()
_EMPTY = object()
_DUNDER = frozenset(k for k in vars(builtins) if k.startswith("__"))


def _filled(cell: Any) -> bool:
    try:
        cell.cell_contents  # noqa: B018 - an empty cell raises
    except ValueError:
        return False
    return True


def arm() -> Tripwire:
    """The snapshot of the project's code and the threads now (taken before an agent's code runs)."""
    return Tripwire()
