"""What the bad-input tests assert of a refused command: exit status 2, one to three lines on
stderr that say what was wrong (the words asked for), no traceback, and, given a folder, not one
of its files changed (an atomic rewrite is a new inode, an edit in place a new mtime)."""

from __future__ import annotations

from pathlib import Path

from uavrl.experiments.cli import main


def snapshot(root: Path) -> dict[str, tuple[int, int, int, int]]:
    """Every path below ``root``: (mode, size, inode, mtime in ns)."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_mode, st.st_size, st.st_ino, st.st_mtime_ns)
    return out


def refused(capsys, argv: list[str], *words: str, root: Path | None = None) -> str:
    """Run ``uavrl ARGV`` in this process; assert it is refused as above; its stderr."""
    capsys.readouterr()
    before = snapshot(root) if root is not None else None
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    if root is not None:
        assert snapshot(root) == before, argv
    return err
