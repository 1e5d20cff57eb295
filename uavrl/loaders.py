"""Readers of the files a run directory holds (JSON, .npz): a corrupt file is one line.

Every reader names the file and what is wrong with it (missing, truncated, not JSON, the wrong
type) in a :class:`~uavrl.errors.FileError`, and nothing is unpickled: ``.npz`` files are read with
``allow_pickle=False``, so an object array is refused rather than executed.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from uavrl.errors import FileError

MAX_JSON_BYTES = 16 * 1024 * 1024


def read_json(path: str | Path, what: str, kind: type = dict) -> Any:
    """The JSON value of ``path``, which must be a ``kind`` (dict or list); one-line errors.

    NaN and infinity literals are refused (they are not JSON).
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise FileError(what, path, "missing", "a file written by uavrl")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_JSON_BYTES + 1)
    except OSError as exc:
        raise FileError(what, path, f"unreadable ({exc.strerror})", "a readable file") from None
    if len(raw) > MAX_JSON_BYTES:
        raise FileError(what, path, "too large", f"at most {MAX_JSON_BYTES} bytes")
    try:
        value = json.loads(raw.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError:
        raise FileError(what, path, "not UTF-8", "JSON written by uavrl") from None
    except (json.JSONDecodeError, ValueError) as exc:
        detail = f"line {exc.lineno}" if isinstance(exc, json.JSONDecodeError) else "NaN or infinity"
        raise FileError(what, path, f"not valid JSON ({detail})", "JSON written by uavrl") from None
    except RecursionError:
        raise FileError(what, path, "nested too deeply", "JSON written by uavrl") from None
    if not isinstance(value, kind):
        raise FileError(what, path, f"holds a {type(value).__name__}", f"a JSON {kind.__name__}")
    return value


def _no_constant(name: str) -> Any:
    raise ValueError(name)


def read_npz(path: str | Path, what: str) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read without pickles; one-line errors."""
    path = Path(path)
    if not path.is_file():
        raise FileError(what, path, "missing", "a file written by uavrl")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise FileError(what, path, "a bare array, not an .npz archive", "an .npz archive")
            return {k: data[k] for k in data.files}
    except FileError:
        raise
    except ValueError as exc:
        problem = "holds pickled objects" if "pickle" in str(exc) else "unreadable"
        raise FileError(what, path, f"{problem} ({type(exc).__name__})", "an .npz of plain arrays") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as exc:
        raise FileError(
            what, path, f"truncated or corrupt ({type(exc).__name__})", "a complete .npz"
        ) from None


def finite(value: Any) -> bool:
    """Whether ``value`` is a real, finite number (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
