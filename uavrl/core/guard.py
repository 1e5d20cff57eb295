"""The harness's seal over a learning-track agent's code: introspection that would reach the
training world is refused while the agent runs (PEP 578 audit hooks).

A learning-track agent is handed the env API of its training world (:mod:`uavrl.agents.env_view`),
whose world lives in a suspended generator frame: no attribute, ``__dict__``, closure, argument or
module global of what the agent holds leads to it. What is left in one Python process are the
interpreter's own views of every object and frame; :func:`sealed` refuses them while the harness
runs the agent's code (its construction, ``learn``, ``act``, ``reset_episode``, ``save``,
``checkpoint``, ``restore``):

- ``gc.get_objects``, ``gc.get_referrers``, ``gc.get_referents`` (every tracked object);
- ``sys._current_frames`` (other threads' stacks);
- a generator's, coroutine's or async generator's frame (``gi_frame``, ``cr_frame``, ``ag_frame``,
  what ``inspect.getgeneratorlocals`` reads): the world's frame;
- ``sys.settrace`` / ``sys.setprofile`` (a tracer is handed every frame that runs, the world's
  included).

A refused call raises :class:`SealError`, and the seal counts it (:func:`refusals`): the harness
marks such a run. :func:`check_unsealed` lets model-reading code (building a world, the planner)
refuse a sealed caller unless it is the harness's own world code (:func:`harness_code`).

What this cannot stop (Python is one address space): ``ctypes`` reads any memory (the foreign
calls numba and llvmlite make cannot be told from an agent's), and code in the process can rewrite
the harness's own Python (monkeypatching the engine or this module: :mod:`uavrl.core.tamper`'s
tripwire notices a plain patch after the call that made it, see docs/tracks.md).
``sys._getframe`` (what ``warnings``, ``logging`` and ``collections.namedtuple`` call) stays
allowed: the harness keeps no world in the locals of a frame below the agent's.
"""

from __future__ import annotations

import sys
import weakref
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from types import CodeType
from typing import Any

from uavrl.core.errors import UavrlError

REFUSED_EVENTS = frozenset(
    {
        "gc.get_objects",
        "gc.get_referrers",
        "gc.get_referents",
        "sys._current_frames",
        "sys.settrace",
        "sys.setprofile",
    }
)
"""Audit events refused while sealed."""
REFUSED_ATTRIBUTES = frozenset({"gi_frame", "cr_frame", "ag_frame"})
"""Attributes (audited as ``object.__getattr__``) refused while sealed."""


class SealError(UavrlError, PermissionError):
    """A learning-track agent's code asked for what the seal refuses."""


def _state() -> Iterator[Any]:
    """The seal's state: its depth, the frames that sealed it, the refusals. Held in a generator's
    frame (refused while sealed) and changed only by :func:`sealed`'s own frames."""
    depth, owners, refused, ever = 0, [], [], False
    bound: list[tuple[weakref.ref, Any]] = []  # (the bound agent, its tripwire or None)
    harness: set[CodeType] = set()
    reply: Any = None
    while True:
        op, arg = yield reply
        reply = None
        if op == "depth":
            reply = depth
        elif op == "refused":
            refused.append(str(arg))
        elif op == "refusals":
            reply = list(refused)
        elif op == "harness":  # before anything was ever sealed only (the harness's imports)
            if ever:
                reply = SealError("harness code is registered before the first seal only")
            else:
                harness.add(arg)
        elif op == "is_harness":
            reply = arg in harness
        elif op == "bind":  # binding only ever seals more: anyone may
            obj, wire = arg
            bound = [(r, w) for r, w in bound if r() is not None]
            if not any(r() is obj for r, _ in bound):
                bound.append((weakref.ref(obj), wire))
        elif op == "is_bound":
            reply = any(r() is arg for r, _ in bound)
        elif op == "check":  # the bound object's tripwire, run here: its snapshot never leaves
            obj, after = arg
            for r, wire in bound:
                if r() is obj and wire is not None:
                    try:
                        wire.check(after)
                    except SealError as exc:
                        refused.append(str(exc))
                        reply = exc
        else:  # enter / leave: only through _change, and left by the sealed() frame that entered
            caller = sys._getframe(1)
            owner = caller.f_back
            if caller.f_code is not _CHANGE_CODE or owner is None or owner.f_code is not _SEALED_CODE:
                reply = SealError("the seal is changed by the harness's sealed() block only")
            elif op == "enter":
                depth += 1
                ever = True
                owners.append(owner)
            elif owners and owners[-1] is owner:
                depth -= 1
                owners.pop()
            else:
                reply = SealError("the seal is left only by the block that entered it")


_STATE = _state()
next(_STATE)
_SEND = _STATE.send


def _install(send: Any = _SEND) -> None:
    def hook(event: str, args: tuple, send: Any = send) -> None:
        if event == "object.__getattr__":
            if len(args) < 2 or args[1] not in REFUSED_ATTRIBUTES:
                return
            event = f"{type(args[0]).__name__}.{args[1]}"
        elif event not in REFUSED_EVENTS:
            return
        try:
            depth = send(("depth", None))
        except ValueError:  # the state is busy in another thread: refuse (fail closed)
            depth = 1
        if depth:
            with suppress(ValueError):
                send(("refused", event))
            raise SealError(f"{event} is refused to a learning-track agent (the harness holds its world)")

    sys.addaudithook(hook)


_install()


@contextmanager
def sealed() -> Iterator[None]:
    """Refuse the introspection listed above while the block runs (nested blocks stack)."""
    _change("enter")
    try:
        yield
    finally:
        _change("leave")


def _change(op: str) -> None:
    err = _SEND((op, None))
    if err is not None:
        raise err


_CHANGE_CODE = _change.__code__
_SEALED_CODE = sealed.__wrapped__.__code__


def is_sealed() -> bool:
    """Whether a learning-track agent's code may be running (the harness has sealed)."""
    return bool(_SEND(("depth", None)))


def refusals() -> list[str]:
    """Every refused event so far in this process (the run's harness compares counts)."""
    return list(_SEND(("refusals", None)))


def harness_code(code: CodeType) -> None:
    """Register ``code`` (a function's ``__code__``) as the harness's world code, from whose frames
    :func:`check_unsealed` lets model-reading code run while sealed."""
    err = _SEND(("harness", code))
    if err is not None:
        raise err


def bind(obj: Any, tripwire: Any = None) -> None:
    """Mark ``obj`` (a learning-track agent the harness built on an env view) as sealed for its
    lifetime: :func:`is_bound` answers True. Nothing unbinds it, and the mark lives in the seal's
    own state, not on the object (which the agent could change). ``tripwire``: the snapshot of the
    harness's code taken before the agent's code first ran (:func:`uavrl.core.tamper.arm`), kept
    here (a bound object is bound once: a second bind changes nothing) and run by :func:`check`."""
    _SEND(("bind", (obj, tripwire)))


def check(obj: Any, after: str) -> None:
    """Run bound ``obj``'s tripwire (:class:`uavrl.core.tamper.Tripwire`): a
    :class:`~uavrl.core.tamper.TamperError` naming what changed during ``after`` (a description
    of the agent's call), counted among the refusals; nothing for an object not bound."""
    err = _SEND(("check", (obj, str(after))))
    if err is not None:
        raise err


def is_bound(obj: Any) -> bool:
    """Whether :func:`bind` marked ``obj``."""
    return bool(_SEND(("is_bound", obj)))


def check_unsealed(what: str) -> None:
    """Raise :class:`SealError` when sealed and no frame of the harness's world code is on the
    stack: ``what`` (building a world, the planner) is not for a learning-track agent."""
    if not is_sealed():
        return
    frame = sys._getframe(1)
    while frame is not None:
        if _SEND(("is_harness", frame.f_code)):
            return
        frame = frame.f_back
    _SEND(("refused", what))
    raise SealError(f"{what} is refused to a learning-track agent (the env API is what it is handed)")
