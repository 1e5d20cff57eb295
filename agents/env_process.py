"""Training across a process boundary: a learning-track agent's env view whose world lives in a
child process, so the agent's process never holds (or builds) a simulator, a backend or a world.

The in-process barrier (:mod:`uavrl.agents.env_view`) keeps the world in a suspended generator's
frame and seals the introspection that reaches it (:mod:`uavrl.core.guard`); inside one Python
process that can be bypassed (docs/tracks.md: a forged ``co_filename``, a signal handler's frame,
finalisers, ``atexit``, import hooks and threads run unsealed, ``ctypes``). With ``isolation:
process`` the harness starts a fresh ``python -I`` running :func:`main` (a fresh interpreter, as the
evaluation worker is: nothing of the agent's process is inherited), hands it the world's recipe
(``build``, pickled by the harness before the agent's code first runs) and gives the agent the
same :class:`~uavrl.agents.env_view.EnvView` class over a pipe: every call of the view, and of
every :class:`~uavrl.agents.env_view.BatchEnvView` it builds (a batched learner's B copies, the
``BatchedSimulator`` then living in the child), is one round trip. This is the pattern of SB3's
``SubprocVecEnv`` and gymnasium's ``AsyncVectorEnv`` (a worker per environment, commands over a
pipe), with two differences that matter here:

- **what the agent sends is never unpickled**: a call is a JSON header and raw numeric arrays
  (:func:`encode_call` / :func:`decode_call`: numbers, strings, lists, tuples, dicts, arrays of
  numeric dtypes, a PCG64 generator's state, a batched step's arrays); the child turns it back
  into plain values, so nothing the agent writes into the pipe runs code in the child;
- **what comes back is unpickled by a restricted unpickler** (:class:`_ReplyUnpickler`) that
  builds only plain data classes (numpy arrays and scalars, the step results, the task view, the
  config, the project's error types); a simulator, a backend, a scenario or any world class cannot
  cross, so the agent's process cannot be handed one even by a bug in an op.

The world's own side in the child is the in-process one unchanged (the same ops, the same
generator frame), so an isolated run plays the same episodes bit for bit
(``tests/test_env_process.py``). The cost is one pipe round trip per call: a batched learner makes
two per joint step (its step and its observation); ``uavrl bench --learners`` times it.

What this does not close: the child runs as the same OS user, so the agent's process could read
its memory (``/proc/<pid>/mem``, ptrace), and files on disk (the committed plan cache) are
readable by any process of that user; the published layouts' seeds are public, so an agent can
rebuild one itself (the fresh split shows that up). docs/tracks.md says so.
"""

from __future__ import annotations

import builtins
import contextlib
import io
import json
import pickle
import struct
import subprocess
import sys
import weakref
from collections.abc import Callable
from typing import IO, Any

import numpy as np
from uavrl.agents.env_view import BatchEnvView, EnvView

# what the replies carry: imported now, so that unpickling one (while the agent's code runs,
# sealed) imports nothing new
import uavrl.core.config
import uavrl.core.errors
import uavrl.engine.batched
import uavrl.engine.simulator
import uavrl.world.grid
from uavrl.core.errors import UavrlError
from uavrl.core.frames import read_frame, serve_stdio, write_frame

ISOLATIONS = ("frame", "process")
"""Where a learning-track agent's training world lives: ``frame`` (in the agent's process, in the
view's generator frame, sealed) or ``process`` (in a child process: this module)."""
_MAX_MESSAGE = 1 << 31
_NUMERIC_KINDS = "biuf"


class EnvProcessError(UavrlError):
    """The training world's process failed or was handed a message it does not take."""


# ----------------------------------------------------------------------------- framing
def _write(stream: IO[bytes], body: bytes) -> None:
    write_frame(stream, body)


def _read(stream: IO[bytes]) -> bytes:
    return read_frame(stream, _MAX_MESSAGE)


# ----------------------------------------------------------------------------- agent -> world
def _tree(value: Any, arrays: list[np.ndarray]) -> Any:
    """``value`` as JSON with its arrays moved to ``arrays`` (tags ``$a``, ``$s``, ``$t``, ``$d``,
    ``$rng``, ``$step``); TypeError for anything else."""
    if isinstance(value, np.generic):  # before float: np.float64 is one
        return {"$s": _tree(np.asarray(value), arrays)["$a"]}
    if value is None or type(value) in (bool, int, float, str):
        return value
    for plain in (bool, int, float, str):  # a subclass (an IntEnum, a str Enum): its plain value
        if isinstance(value, plain):
            return plain(value)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _NUMERIC_KINDS or value.dtype.fields is not None:
            raise TypeError(f"an array of dtype {value.dtype} cannot be sent to the training world")
        arrays.append(value)
        return {"$a": len(arrays) - 1}
    if isinstance(value, tuple):
        return {"$t": [_tree(v, arrays) for v in value]}
    if isinstance(value, list):
        return [_tree(v, arrays) for v in value]
    if isinstance(value, dict):
        if not all(type(k) is str for k in value):
            raise TypeError("a dict sent to the training world has string keys only")
        return {"$d": {k: _tree(v, arrays) for k, v in value.items()}}
    if isinstance(value, np.random.Generator):
        state = value.bit_generator.state
        if state.get("bit_generator") != "PCG64":
            raise TypeError("the episode's random start takes a numpy Generator over PCG64")
        return {"$rng": json.loads(json.dumps(state))}
    if type(value) is uavrl.engine.batched.BatchStep:
        return {"$step": {f: _tree(np.asarray(getattr(value, f)), arrays) for f in type(value).__slots__}}
    raise TypeError(f"a {type(value).__name__} cannot be sent to the training world")


def encode_call(view: int, op: str, args: tuple[Any, ...]) -> bytes:
    """One call of view ``view``'s ``op`` on ``args``: a JSON header and the raw arrays."""
    arrays: list[np.ndarray] = []
    tree = _tree(tuple(args), arrays)
    parts, specs = [], []
    for a in arrays:
        specs.append([a.dtype.str, list(a.shape), bool(a.flags.writeable)])
        parts.append(a.tobytes(order="C"))
    header = json.dumps({"view": int(view), "op": str(op), "args": tree, "arrays": specs}).encode()
    return struct.pack("<I", len(header)) + header + b"".join(parts)


def _plain(tree: Any, arrays: list[np.ndarray]) -> Any:
    if tree is None or isinstance(tree, (bool, int, float, str)):
        return tree
    if isinstance(tree, list):
        return [_plain(v, arrays) for v in tree]
    if not isinstance(tree, dict) or len(tree) != 1:
        raise ValueError("a call's arguments are plain values only")
    ((tag, body),) = tree.items()
    if tag == "$a":
        return arrays[int(body)]
    if tag == "$s":
        return arrays[int(body)][()]
    if tag == "$t":
        return tuple(_plain(v, arrays) for v in body)
    if tag == "$d":
        return {str(k): _plain(v, arrays) for k, v in body.items()}
    if tag == "$rng":
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = body
        return rng
    if tag == "$step":
        fields = uavrl.engine.batched.BatchStep.__slots__
        if set(body) != set(fields):
            raise ValueError("a batched step's arrays are its fields exactly")
        return uavrl.engine.batched.BatchStep(**{f: _plain(body[f], arrays) for f in fields})
    raise ValueError(f"tag {tag!r} is not a plain value")


def decode_call(data: bytes) -> tuple[int, str, tuple[Any, ...]]:
    """What :func:`encode_call` wrote; ValueError for anything else (no code runs on decoding)."""
    if len(data) < 4:
        raise ValueError("message too short")
    (n,) = struct.unpack("<I", data[:4])
    head = json.loads(data[4 : 4 + n].decode())
    if not isinstance(head, dict) or set(head) != {"view", "op", "args", "arrays"}:
        raise ValueError("a call is an object of view, op, args and arrays")
    arrays, at = [], 4 + n
    for dtype, shape, writeable in head["arrays"]:
        dt = np.dtype(str(dtype))
        if dt.kind not in _NUMERIC_KINDS or dt.fields is not None or dt.subdtype is not None:
            raise ValueError(f"an array of dtype {dtype} is not allowed")
        if not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ValueError(f"an array of shape {shape} is not allowed")
        count = int(np.prod(shape, dtype=np.int64))
        size = count * dt.itemsize
        if at + size > len(data):
            raise ValueError("an array runs past the message")
        a = np.frombuffer(data, dtype=dt, count=count, offset=at).reshape(shape).copy()
        a.setflags(write=bool(writeable))
        arrays.append(a)
        at += size
    if at != len(data):
        raise ValueError("trailing bytes after the arrays")
    args = _plain(head["args"], arrays)
    if not isinstance(args, tuple):
        raise ValueError("a call's arguments are a tuple")
    return int(head["view"]), str(head["op"]), args


# ----------------------------------------------------------------------------- world -> agent
_REPLY_CLASSES: dict[str, frozenset[str]] = {
    "builtins": frozenset(
        {"tuple", "list", "dict", "set", "frozenset", "complex", "slice", "bytearray", "object"}
        | {n for n, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, Exception)}
    ),
    "copyreg": frozenset({"_reconstructor"}),
    "collections": frozenset({"OrderedDict"}),
    "numpy": frozenset({"ndarray", "dtype", "bool_"}),
    "numpy.core.multiarray": frozenset({"_reconstruct", "scalar"}),
    "numpy._core.multiarray": frozenset({"_reconstruct", "scalar"}),
    "numpy.core.numeric": frozenset({"_frombuffer"}),
    "numpy._core.numeric": frozenset({"_frombuffer"}),
    "uavrl.engine.simulator": frozenset({"StepResult", "EpisodeStats"}),
    "uavrl.engine.batched": frozenset({"BatchStep"}),
    "uavrl.agents.view": frozenset({"TaskView"}),
    "uavrl.world.grid": frozenset({"FlightGrid", "AreaMasks"}),
}
"""The classes a reply may build: plain data only (a world class is refused on the agent's side)."""
_REPLY_MODULES = ("uavrl.core.config", "uavrl.core.errors", "numpy.dtypes")
"""Modules every class of which is plain data (the task's config, the project's errors, dtypes)."""


class _ReplyUnpickler(pickle.Unpickler):
    """The agent's side's unpickler: plain data classes only, and the child's views as handles."""

    def __init__(self, data: bytes, world: _World) -> None:
        super().__init__(io.BytesIO(data))
        self._world = world

    def find_class(self, module: str, name: str) -> Any:
        if name in _REPLY_CLASSES.get(module, ()) or module in _REPLY_MODULES:
            value = super().find_class(module, name)
            if isinstance(value, type):
                return value
            if module.startswith("numpy") or module == "copyreg":
                return value
        raise pickle.UnpicklingError(f"{module}.{name} is not sent to a learning-track agent's process")

    def persistent_load(self, pid: Any) -> Any:
        kind, view = pid
        if kind != "batch":
            raise pickle.UnpicklingError(f"unknown view kind {kind!r}")
        return _attach(BatchEnvView, _RemoteCall(self._world, int(view)))


class _ReplyPickler(pickle.Pickler):
    """The child's pickler: a view the world hands back stays in the child, as a handle."""

    def __init__(self, file: IO[bytes], views: dict[int, Any]) -> None:
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._views = views

    def persistent_id(self, obj: Any) -> Any:
        if isinstance(obj, BatchEnvView):
            key = len(self._views)
            self._views[key] = obj
            return ("batch", key)
        if isinstance(obj, EnvView):
            raise TypeError("a world's view is not sent whole")
        return None


# ----------------------------------------------------------------------------- the agent's side
class _World:
    """The harness's line to the child (its process and pipes). An agent that finds it can send
    calls only: the child answers the env API's ops and nothing else."""

    def __init__(self, build: Callable[[], Any]) -> None:
        recipe = pickle.dumps(build, protocol=pickle.HIGHEST_PROTOCOL)  # before the child starts
        self._proc = subprocess.Popen(
            [sys.executable, "-I", "-c", "from uavrl.agents.env_process import main; main()"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        self._closer = weakref.finalize(self, _close, self._proc)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        try:
            _write(self._proc.stdin, recipe)
            data = _read(self._proc.stdout)  # the world is built (or its error raised) first
        except (OSError, EOFError, ValueError) as exc:
            raise EnvProcessError(f"training world's process: the pipe failed: {exc}") from None
        ok, value = _ReplyUnpickler(data, self).load()
        if not ok:
            raise value

    @property
    def pid(self) -> int:
        return int(self._proc.pid)

    def call(self, view: int, op: str, args: tuple[Any, ...]) -> Any:
        proc = self._proc
        assert proc.stdin is not None and proc.stdout is not None
        try:
            _write(proc.stdin, encode_call(view, op, args))
            data = _read(proc.stdout)
        except (OSError, EOFError, ValueError) as exc:
            raise EnvProcessError(f"training world's process: the pipe failed: {exc}") from None
        ok, value = _ReplyUnpickler(data, self).load()
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """End the child (it exits when its pipe closes)."""
        self._closer()


def _close(proc: subprocess.Popen) -> None:
    for stream in (proc.stdin, proc.stdout):
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class _RemoteCall:
    """A view's line to its world in the child: ``(op, *args) -> value`` over the pipe."""

    __slots__ = ("_world", "_view")

    def __init__(self, world: _World, view: int) -> None:
        self._world = world
        self._view = view

    def __call__(self, op: str, *args: Any) -> Any:
        return self._world.call(self._view, op, args)


def _attach(cls: type, call: _RemoteCall) -> Any:
    view = cls.__new__(cls)
    view._call = call
    view._published()
    return view


def process_view(build: Callable[[], Any]) -> EnvView:
    """The :class:`~uavrl.agents.env_view.EnvView` of the world ``build()`` makes, built and kept
    in a child process (``build``: a picklable recipe, e.g. a ``functools.partial`` of a module
    function; pickled here, before any agent code runs). The child ends when the view (and every
    batch view it built) is dropped, or at :func:`close`."""
    return _attach(EnvView, _RemoteCall(_World(build), 0))


def is_process_view(view: Any) -> bool:
    """Whether ``view`` (an env or batch view) is served by a child process."""
    return isinstance(getattr(view, "_call", None), _RemoteCall)


def child_pid(view: Any) -> int:
    """The process id of ``view``'s world (a process view's)."""
    return view._call._world.pid


def close(view: Any) -> None:
    """End ``view``'s child process now (a process view; nothing otherwise)."""
    if is_process_view(view):
        view._call._world.close()


def make_view(build: Callable[[], Any], isolation: str = "frame") -> EnvView:
    """The env view of ``build()``'s world where ``isolation`` (:data:`ISOLATIONS`) puts it."""
    if isolation == "process":
        return process_view(build)
    if isolation == "frame":
        return EnvView(build)
    from uavrl.core.errors import ConfigError

    raise ConfigError("isolation", isolation, " or ".join(ISOLATIONS))


def run_view_episode(agent: Any, env: EnvView, seed: int | None = None) -> None:
    """Play one greedy episode of a learning-track ``agent`` on ``env`` (reset with ``seed``):
    what :func:`uavrl.agents.base.run_episode` plays on a simulator, step for step (the same
    observation, the same TaskView), with the world behind the view (in a child process for a
    :func:`process_view`), so no frame of the caller holds it."""
    env.reset(seed=seed)
    agent.reset_episode(env.view)
    while not env.done:
        env.step(agent.act(env.observe(agent.observation_mode), env.view))


# ----------------------------------------------------------------------------- the child's side
def serve(inp: IO[bytes], out: IO[bytes]) -> None:
    """The child's loop: build the world from the harness's recipe (the first message, the only
    one unpickled), then answer every call until the pipe closes. A call it cannot decode ends it
    with one line on stderr."""
    try:
        build = pickle.loads(_read(inp))
    except EOFError:
        return
    views: dict[int, Any] = {}
    try:
        views[0] = EnvView(build)
        del build
        reply: tuple[bool, Any] = (True, None)
    except Exception as exc:  # noqa: BLE001 - the harness raises it
        reply = (False, _bare(exc))
    while True:
        buf = io.BytesIO()
        try:
            _ReplyPickler(buf, views).dump(reply)
        except Exception as exc:  # noqa: BLE001 - a value that cannot be sent: say so
            buf = io.BytesIO()
            _ReplyPickler(buf, views).dump((False, EnvProcessError(f"a reply cannot be sent: {exc}")))
        try:
            _write(out, buf.getvalue())
            data = _read(inp)
        except (EOFError, OSError):  # the harness's side ended: so does the world
            return
        try:
            view, op, args = decode_call(data)
        except Exception as exc:  # noqa: BLE001 - a call not of the protocol ends the child
            print(f"training world's process: refused a message: {exc}", file=sys.stderr)
            return
        if view not in views:
            reply = (False, EnvProcessError(f"no view {view} in the training world's process"))
            continue
        try:
            reply = (True, views[view]._call(op, *args))
        except Exception as exc:  # noqa: BLE001 - handed back, without the world's frames
            reply = (False, _bare(exc))


def _bare(exc: BaseException) -> BaseException:
    exc.__traceback__ = None
    exc.__context__ = exc.__cause__ = None
    return exc


def main() -> None:
    """Serve on the original stdin/stdout (anything printed goes to stderr); Ctrl-C is the
    harness's to handle (the child ends when its pipe closes)."""
    serve_stdio(serve)


if __name__ == "__main__":
    main()
