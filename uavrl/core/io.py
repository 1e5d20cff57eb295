"""Files: atomic writes, and the checks every output path passes before anything is written.

Every results file is written to a temporary file beside it, fsynced and renamed onto its name, so
that a reader (or a run killed half-way) sees either the old file or the new one, never a
half-written one. The file gets the usual mode (``0666`` less the umask, ``0644`` by default),
not the ``0600`` of the temporary file.

The rename would *replace* whatever has the name, so :func:`check_output_file` and
:func:`check_output_dir` refuse (with a one-line :class:`~uavrl.core.errors.ConfigError`) a target
that is a device, FIFO, socket or other special file, an existing file where a directory is
wanted (or the reverse), a path below a file, and a directory no one may write.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from uavrl.core.errors import ConfigError
from uavrl.core.loaders import file_kind, read_text


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check_parents(field: str, path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a directory someone may write."""
    parent = path.parent
    while True:
        try:
            st = parent.stat()
        except FileNotFoundError:
            if parent == parent.parent:
                return
            parent = parent.parent
            continue
        except OSError as exc:
            raise ConfigError(field, str(path), f"a path that can be created ({exc.strerror})") from None
        if not stat.S_ISDIR(st.st_mode):
            kind = file_kind(st.st_mode)
            raise ConfigError(field, str(path), f"a path not below a file ({parent} is {kind})")
        _check_writable(field, path, parent, st)
        return


def _check_writable(field: str, path: Path, directory: Path, st: os.stat_result) -> None:
    # root may write anywhere; a directory without any write bit is still treated as read-only
    if not os.access(directory, os.W_OK | os.X_OK) or not st.st_mode & 0o222:
        raise ConfigError(field, str(path), f"a path in a writable directory ({directory} is read-only)")


def check_path_text(field: str, text: str) -> Path:
    """The path a command-line argument names, from its raw text (``Path('')`` is ``.``, so the
    text itself is checked): an empty path, one of whitespace only, one made only of ``.`` and
    ``/`` (``.``, ``./``, ``..``) and one holding a NUL or a line break are refused with a
    ConfigError naming ``field``."""
    if not isinstance(text, str) or text.strip() == "":
        raise ConfigError(field, text, "a path (it is empty or whitespace; name a file or directory)")
    if set(text) <= {".", "/"} and text != "/":
        allowed = "a path other than '.' or '..' (name it, e.g. ./runs/x, or give its full path)"
        raise ConfigError(field, text, allowed)
    if any(c in text for c in "\0\n\r"):
        raise ConfigError(field, text, "a path without NUL or line breaks")
    return Path(text)


def _stat_output(field: str, path: Path, what: str) -> os.stat_result | None:
    """``os.stat(path)`` of an output path, None where nothing is there yet; ConfigError (naming
    ``field``) for a path below a file, or ``what`` that cannot be looked at."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        _check_parents(field, path)
        raise ConfigError(field, str(path), "a path not below a file") from None
    except OSError as exc:
        raise ConfigError(field, str(path), f"{what} that can be written ({exc.strerror})") from None


def check_output_file(field: str, path: str | Path) -> Path:
    """``path`` may be written as a file: absent, or a regular file, in a writable directory.

    Raises ConfigError (naming ``field``) for a directory, device, FIFO, socket, a path below a
    file or in a read-only directory. Creates nothing.
    """
    if isinstance(path, str):
        check_path_text(field, path)
    path = Path(path)
    if str(path) in ("", ".") or path.name in ("", ".", ".."):
        raise ConfigError(field, str(path), "a file name")
    st = _stat_output(field, path, "a path")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ConfigError(field, str(path), f"a regular file or a new name (it is {file_kind(st.st_mode)})")
    _check_parents(field, path)
    return path


def check_output_dir(field: str, path: str | Path) -> Path:
    """``path`` may be used as an output directory: absent (creatable) or a writable directory.

    Raises ConfigError (naming ``field``) for a file, device or other special file, a path below a
    file, or a read-only directory. Creates nothing.
    """
    if isinstance(path, str):
        check_path_text(field, path)
    path = Path(path)
    if str(path).strip() == "":
        raise ConfigError(field, str(path), "a directory path")
    st = _stat_output(field, path, "a directory")
    if st is None:
        _check_parents(field, path)
    elif not stat.S_ISDIR(st.st_mode):
        raise ConfigError(field, str(path), f"a directory or a new name (it is {file_kind(st.st_mode)})")
    else:
        _check_writable(field, path, path, st)
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is fsynced and renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The final file
    has mode ``0666 & ~umask``. Raises ConfigError, before writing, when ``path`` is not a
    regular file or a new name (the rename would replace a device or a directory).
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise ConfigError("output file", str(path), "a path not below a file") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ConfigError(
            "output file", str(path), f"a regular file or a new name (it is {file_kind(st.st_mode)})"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def fsync_dir(directory: str | Path) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def exchange_dirs(a: str | Path, b: str | Path) -> bool:
    """Swap the names of the folders ``a`` and ``b`` in one system call (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``), so that no moment exists when either name is missing; True when swapped,
    False (nothing changed) where the system or the file system cannot do it."""
    import ctypes
    import errno
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # a C library without it (glibc < 2.28, musl)
        return False
    at_fdcwd, rename_exchange = -100, 2
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False  # the kernel or the file system has no exchange
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a new temporary folder beside ``path``; on success its files are fsynced and the
    folder takes ``path``'s place, so the files written into it appear together or not at all.

    ``path`` absent (or an empty folder): one rename. ``path`` a folder with files: the two folders
    swap names in one call (:func:`exchange_dirs`), then the old files are removed, so a kill at
    any moment leaves ``path`` holding the whole old set or the whole new one. Where the system
    cannot swap two names (not Linux, or a file system without ``RENAME_EXCHANGE``) the old folder
    is renamed aside and the new one renamed in: a kill between those two renames leaves no
    ``path`` and the old files in ``.NAME.*.old`` beside it, never a mix of old and new files. On
    an exception the temporary folder is removed and ``path`` is left as it was. Raises
    ConfigError, before writing, when ``path`` is something other than a folder or a new name.
    """
    path = Path(path)
    if os.path.lexists(path) and (path.is_symlink() or not path.is_dir()):
        raise ConfigError("output folder", str(path), "a folder or a new name")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        for f in tmp.iterdir():
            if f.is_file():
                with open(f, "rb+") as fh:
                    os.fsync(fh.fileno())
                os.chmod(f, 0o666 & ~_umask())
        os.chmod(tmp, 0o777 & ~_umask())
        fsync_dir(tmp)
        if os.path.lexists(path) and any(path.iterdir()):
            if exchange_dirs(tmp, path):  # path: the new files; tmp: the old ones
                fsync_dir(path.parent)
                shutil.rmtree(tmp, ignore_errors=True)
                return
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.replace(path, old)  # onto the empty folder just made
            os.replace(tmp, path)
            fsync_dir(path.parent)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)  # a new name, or onto an empty folder
            fsync_dir(path.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def readable_log(path: str | Path) -> str:
    """The lines of the text log ``path`` so far ("" when absent); a folder, device or non-UTF-8
    file in its place is a one-line FileError (and is kept): a command calls it before it writes
    anything else, so a log :func:`append_line` would refuse refuses the command first."""
    path = Path(path)
    return read_text(path, path.name) if os.path.lexists(path) else ""


def append_line(path: str | Path, line: str) -> None:
    """Add ``line`` and a newline at the end of the text file ``path`` (created when absent) by an
    atomic rewrite, so a kill mid-write leaves the old lines whole, never half a line."""
    path = Path(path)
    old = readable_log(path)
    if old and not old.endswith("\n"):
        old += "\n"
    atomic_write_text(path, old + line + "\n")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_with(path: str | Path, writer: Callable[[IO[bytes]], None]) -> None:
    """Call ``writer`` on a binary file handle open on a temporary file, then rename it."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer(fh)


def finite_or_none(value: object) -> object:
    """``value`` with every float that is NaN or infinite replaced by None, through dicts, lists
    and tuples (tuples become lists): what strict JSON can hold."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if hasattr(value, "dtype") and hasattr(value, "tolist"):  # numpy scalars and arrays
        return finite_or_none(value.tolist())
    return value


def strict_json(value: object, **kwargs: object) -> str:
    """``json.dumps`` of :func:`finite_or_none` of ``value`` with ``allow_nan=False``: a missing or
    undefined number is written as null, never as the ``NaN`` or ``Infinity`` that strict JSON
    parsers (JavaScript's, jq's) refuse."""
    return json.dumps(finite_or_none(value), allow_nan=False, **kwargs)  # type: ignore[arg-type]
