"""Length-prefixed frames on a byte stream: the pipe protocol of the evaluation worker and of a
training world's child process.

A frame is an 8-byte little-endian length followed by that many bytes.
"""

from __future__ import annotations

import os
import signal
import struct
import sys
from collections.abc import Callable
from typing import IO


def write_frame(stream: IO[bytes], body: bytes) -> None:
    """Write ``body`` as one frame and flush the stream."""
    stream.write(struct.pack("<Q", len(body)) + body)
    stream.flush()


def read_frame(stream: IO[bytes], limit: int) -> bytes:
    """Read one frame's body; ``limit`` is the largest body taken, in bytes.

    Raises ``EOFError`` when the other side closed the pipe (before or inside the frame) and
    ``ValueError`` when the announced length is over ``limit``.
    """
    raw = stream.read(8)
    if len(raw) < 8:
        raise EOFError("the other side closed the pipe")
    (n,) = struct.unpack("<Q", raw)
    if n > limit:
        raise ValueError(f"message of {n} bytes (at most {limit})")
    body = stream.read(n)
    if len(body) < n:
        raise EOFError("the other side closed the pipe mid-message")
    return body


def serve_stdio(serve: Callable[[IO[bytes], IO[bytes]], None]) -> None:
    """Run ``serve(inp, out)`` on the process's original stdin/stdout, with anything else printed
    sent to stderr, and SIGINT ignored: Ctrl-C is the harness's to handle (a terminal sends it to
    the whole process group), and the served process ends when its pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    proto_out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    serve(sys.stdin.buffer, proto_out)
