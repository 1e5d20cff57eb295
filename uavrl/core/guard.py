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

**Frames.** The harness keeps no world in the locals of a frame below the agent's (the studies'
evaluation worlds of a learning-track agent are in the evaluation worker, not in this process), and
while sealed the two audited ways to a frame, ``sys._getframe`` (what ``inspect.currentframe``,
``inspect.stack``, ``traceback.walk_stack`` and ``logging.currentframe`` call) and a traceback's
``tb_frame`` (``inspect.trace``, ``traceback.walk_tb``), are refused to every caller but library
code that keeps the frame to itself (:func:`_frame_caller_allowed`): the standard library
(``typing``, ``collections.namedtuple``, ``enum``, ``logging``'s ``findCaller``, the traceback
formatters; not the functions that hand a frame back, :data:`HANDS_FRAMES_BACK`, unless one of
:data:`FRAME_CONSUMERS` called them) and installed third-party packages other than those that
register agents (:data:`AGENT_PACKAGES`: torch's, sympy's and numba's imports and error paths read
a frame's module name while a learner's first call imports them). What is not closed: a
signal handler is handed the interrupted frame with no audit event, and code the agent leaves
behind (a thread still running, a finaliser, an ``atexit`` or import hook, a signal handler) runs
while the harness is not sealed; a function of a listed package that returns frames to its
caller would hand them over, and so would a file the agent writes into the installed packages'
folder, or code it compiles under such a file's name (or ``<frozen ...>``, or renames with
``_imp._fix_co_filename``): the check reads a code object's ``co_filename``, which its author
sets. Only a process boundary closes those (docs/tracks.md).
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
FRAME_EVENTS = frozenset({"sys._getframe", "sys._getframemodulename"})
"""Audit events that hand out a frame, refused while sealed unless :func:`_frame_caller_allowed`."""
FRAME_ATTRIBUTES = frozenset({"tb_frame"})
"""Attributes that hand out a frame, refused while sealed unless :func:`_frame_caller_allowed`."""
HANDS_FRAMES_BACK = frozenset(
    {
        ("inspect", "currentframe"),
        ("inspect", "stack"),
        ("inspect", "trace"),
        ("inspect", "getinnerframes"),
        ("inspect", "getouterframes"),
        ("traceback", "walk_stack"),
        ("traceback", "walk_tb"),
        ("logging/__init__", "<lambda>"),  # logging.currentframe
        ("traceback", "_walk_tb_with_full_positions"),
        ("bdb", "set_trace"),
        ("bdb", "get_stack"),
        ("pdb", "set_trace"),
        ("asyncio/base_tasks", "_task_get_stack"),
    }
)
"""Standard-library functions (module path, function name) that return the frame they read to
their caller: allowed only when called (or, for a generator, resumed) by one of
:data:`FRAME_CONSUMERS` or by installed third-party code (not an agent package's)."""
FRAME_CONSUMERS = frozenset(
    {
        ("traceback", "extended_frame_gen"),  # StackSummary.extract: walk_stack / walk_tb, to text
        ("traceback", "_extract_from_extended_frame_gen"),  # extract_tb, TracebackException
        ("logging/__init__", "findCaller"),  # logging.currentframe, to a file name and line
    }
)
"""The standard library's callers of :data:`HANDS_FRAMES_BACK` that keep the frames to themselves
(any other, e.g. a ``heapq.nlargest`` handed a ``walk_stack`` generator, would pass them on)."""
AGENT_ENTRY_POINTS = "uavrl.agents"
"""The entry-point group agent packages register in (``uavrl.agents.registry.ENTRY_POINT_GROUP``)."""


def _agent_packages() -> frozenset[str]:
    """The top-level packages of every installed distribution that registers an agent: their code
    is an agent's, not a library's, wherever it is installed."""
    from importlib.metadata import entry_points

    try:
        found = entry_points(group=AGENT_ENTRY_POINTS)
    except Exception:  # noqa: BLE001 - a broken distribution's metadata: none known
        return frozenset()
    return frozenset(ep.value.split(":", 1)[0].split(".", 1)[0] for ep in found)


AGENT_PACKAGES = _agent_packages()
"""Installed packages that register agents (:func:`_agent_packages`): refused like the project's
own code. Every other installed third-party package is library code to the seal (torch, numba and
their dependencies, sympy among them, read a frame's module name while a learner's first call
imports them)."""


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


def _library_roots() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the standard library's folders, the third-party package folders), absolute, with a
    trailing separator."""
    import os
    import site
    import sysconfig

    paths = sysconfig.get_paths()
    sites = {paths["purelib"], paths["platlib"], *site.getsitepackages()}
    sites = {os.path.join(os.path.realpath(p), "") for p in sites}
    std = {os.path.join(os.path.realpath(paths[k]), "") for k in ("stdlib", "platstdlib")}
    return tuple(sorted(std)), tuple(sorted(sites))


_STD, _SITES = _library_roots()


def _library_key(filename: str) -> tuple[str, str] | None:
    """("std" or "site", the module path inside it without ``.py``) of a code object's file, or None
    for any other file (the project's own code, an agent's, a file written at run time)."""
    import os

    if filename.startswith("<frozen "):
        return ("std", filename[1:-1])
    path = os.path.realpath(filename)
    for root in _SITES:
        if path.startswith(root):
            return ("site", path[len(root) :].removesuffix(".py"))
    for root in _STD:
        if path.startswith(root):
            return ("std", path[len(root) :].removesuffix(".py"))
    return None


_OWN_CODES: set[CodeType] = set()
"""This module's code objects that read a frame (the seal's own state and check_unsealed)."""


def _frame_caller_allowed(caller: Any) -> bool:
    """Whether the code of frame ``caller``, asking for a frame while sealed, may have it: this
    module's own code; standard-library code that keeps the frame to itself (a function of
    :data:`HANDS_FRAMES_BACK` only when a consumer called it); installed third-party code
    other than an agent package's (:data:`AGENT_PACKAGES`). Everything else (the project's code,
    an agent's) is refused."""
    code = caller.f_code
    if code in _OWN_CODES:
        return True
    key = _library_key(code.co_filename)
    if key is None:
        return False
    kind, module = key
    if kind == "site":
        return module.split("/", 1)[0] not in AGENT_PACKAGES
    if (module, code.co_name) in HANDS_FRAMES_BACK:
        parent = caller.f_back  # its caller, or for a generator the code that resumed it
        up = None if parent is None else _library_key(parent.f_code.co_filename)
        if up is None:
            return False
        if up[0] == "site":
            return up[1].split("/", 1)[0] not in AGENT_PACKAGES
        return (up[1], parent.f_code.co_name) in FRAME_CONSUMERS
    return True


def _install(send: Any = _SEND) -> None:
    import threading

    busy = threading.local()  # only in this closure: a frame check's own frame reads are not checked

    def frame_refused(send: Any) -> bool:
        if getattr(busy, "on", False):
            return False
        busy.on = True
        try:
            try:
                depth = send(("depth", None))
            except ValueError:  # the state is busy (its own frame read, or another thread's call)
                depth = 1  # as if sealed: library code and this module's own code pass
            if not depth:
                return False
            return not _frame_caller_allowed(sys._getframe(2))  # 0: here, 1: the hook
        finally:
            busy.on = False

    def hook(event: str, args: tuple, send: Any = send) -> None:
        if event == "object.__getattr__":
            if len(args) < 2 or not isinstance(args[1], str):
                return
            if args[1] in FRAME_ATTRIBUTES:
                if not frame_refused(send):
                    return
                depth = 1
                event = f"{type(args[0]).__name__}.{args[1]}"
            elif args[1] not in REFUSED_ATTRIBUTES:
                return
            else:
                event = f"{type(args[0]).__name__}.{args[1]}"
                depth = None
        elif event in FRAME_EVENTS:
            if not frame_refused(send):
                return
            depth = 1
        elif event not in REFUSED_EVENTS:
            return
        else:
            depth = None
        if depth is None:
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


_OWN_CODES.update({_state.__code__, check_unsealed.__code__})
