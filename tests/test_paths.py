"""Paths: every path argument of every subcommand refuses an empty, whitespace or ``.``-only path
from its raw text (``Path('')`` is ``.``, so a check after ``Path`` never fires), before any work.

Each case: exit status 2, at most 3 lines on stderr, no traceback, the working directory (where
``.`` would have written) unchanged. The table is built from the parser itself, so a path argument
added later is covered (and one added without ``path_arg`` fails the census test).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pytest
from refusals import refused
from uavrl.experiments.cli import build_parser
from uavrl.experiments.commands.common import path_arg

from uavrl.core.errors import ConfigError
from uavrl.core.io import check_output_dir, check_output_file, check_path_text

BAD = ["", " ", "\t", ".", "./", "..", "./.", "a\nb"]
PATH_WORDS = ("out", "docs", "dir", "file", "load", "save", "config", "figure", "ship", "render")
PATH_WORDS += ("output", "experiment", "directory", "resume", "prefix")


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _path_arguments() -> list[tuple[str, argparse.Action]]:
    out = []
    for name, p in sorted(_subcommands().items()):
        for action in p._actions:
            if action.type is path_arg:
                out.append((name, action))
    return out


def _argv(command: str, action: argparse.Action, value: str) -> list[str]:
    if action.option_strings:
        return [command, action.option_strings[-1], value]
    return [command, value]


CASES = [
    pytest.param(_argv(c, a, v), id=f"{c} {a.option_strings[-1] if a.option_strings else a.dest}={v!r}")
    for c, a in _path_arguments()
    for v in BAD
]


def test_the_table_covers_many_path_arguments():
    assert len(_path_arguments()) >= 20
    assert len(CASES) >= 150


def test_every_argument_named_like_a_path_is_a_path_argument():
    for name, p in _subcommands().items():
        for action in p._actions:
            words = set(action.dest.replace("-", "_").split("_"))
            if action.type in (None, str, Path) and action.nargs != 0 and words & set(PATH_WORDS):
                if isinstance(action.default, bool) or action.const is True and action.type is None:
                    continue
                assert action.type is path_arg, (name, action.dest)


@pytest.mark.parametrize("argv", CASES)
def test_an_empty_or_dot_path_is_refused_before_any_work(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    refused(capsys, argv, "allowed")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("text", BAD)
@pytest.mark.parametrize("check", [check_path_text, check_output_dir, check_output_file])
def test_the_checks_refuse_the_raw_text(check, text):
    with pytest.raises(ConfigError):
        check("--out", text)


@pytest.mark.parametrize("text", ["runs/x", "/tmp", "a b", "./runs", "x.", "..x"])
def test_ordinary_paths_pass(text):
    assert check_path_text("--out", text) == Path(text)
