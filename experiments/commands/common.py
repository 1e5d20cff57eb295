"""What every ``uavrl`` subcommand shares: the one-line parser, argument types, flag groups, and
the dispatch that turns the project's errors into one line and an exit status.

A subcommand is a module of :mod:`uavrl.experiments.commands` with ``NAME``, ``HELP``,
``add_parser(subparsers)`` and ``run(args) -> int``; :data:`uavrl.experiments.commands.GROUPS`
lists them.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from uavrl.core.errors import ConfigError, UavrlError


class Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (exit status 2, as argparse's own)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


HIGHEST = {
    "--seed": 2**31 - 1,
    "--scenario-seed": 2**63 - 1,
    "--layout": 2**63 - 1,
    "--sampler-seed": 2**32 - 1,
}
"""The largest value of the integer arguments that are seeds (a run spec's own bounds); every other
integer argument is a count or a budget, at most :data:`uavrl.experiments.spec.MAX_EPISODES`."""


def int_at_least(low: int, name: str, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]``, refused in one line naming ``name``.

    ``high`` defaults to the bound the value is checked by when it is read back from a run's spec
    (:data:`HIGHEST` for seeds, :data:`uavrl.experiments.spec.MAX_EPISODES` for every count), so a
    value the reader would refuse is never saved."""

    def parse(text: str) -> int:
        from uavrl.experiments.spec import MAX_EPISODES

        top = high if high is not None else HIGHEST.get(name, MAX_EPISODES)
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r:.60}; allowed: an integer >= {low}") from None
        if not low <= value <= top:
            raise argparse.ArgumentTypeError(f"{name} = {value}; allowed: an integer from {low} to {top}")
        return value

    return parse


def path_arg(text: str) -> Path:
    """An argparse type for every path argument: the raw text through
    :func:`uavrl.core.io.check_path_text` (an empty, whitespace or ``.``-only path is refused
    before ``Path`` turns ``''`` into ``.``)."""
    from uavrl.core.io import check_path_text

    try:
        return check_path_text("path", text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(f"{text!r:.80}; allowed: {exc.allowed}") from None


def check_report_files(out: Path | None, md: Path | None) -> None:
    """A study's ``--out`` and ``--md`` files (either None when not given) checked before anything
    trains or plays (not when they are written, after hours): each writable, and not the same file."""
    from uavrl.core.io import check_output_file

    if out is not None:
        check_output_file("--out", out)
    if md is not None:
        check_output_file("--md", md)
        if out is not None and Path(md).resolve() == Path(out).resolve():
            raise ConfigError("--md", str(md), "a file other than --out")


def number_list(flag: str, text: str, allowed: str, accept: Callable[[list[float]], bool]) -> list[float]:
    """A flag's comma-separated numbers (``--shift 0.2,0.4``, ``--budgets 1e5,1e6``), kept only when
    ``accept(values)``: otherwise, or when an item is not a number, one ConfigError naming ``flag``,
    the text and ``allowed``. The units are the flag's own."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(flag, text, allowed) from None
    if not accept(values):
        raise ConfigError(flag, text, allowed)
    return values


def agent_param(text: str) -> tuple[str, str, Any]:
    """An argparse type: ``AGENT.KEY=VALUE`` as (agent, key, value), the value read as YAML."""
    from uavrl.experiments.agent_params import parse_agent_param

    try:
        return parse_agent_param(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def agent_param_args(p: argparse.ArgumentParser, agents: str) -> None:
    """``--agent-param AGENT.KEY=VALUE`` (repeatable): the one declaration of the flag, for every
    command that runs agents (``leaderboard``, ``run``, ``train``, ``tune``); ``agents`` ends its
    help with which agents AGENT may name there."""
    p.add_argument(
        "--agent-param",
        action="append",
        default=[],
        type=agent_param,
        metavar="AGENT.KEY=VALUE",
        help="a hyperparameter of an agent, the value read as YAML (repeatable), checked by the "
        "agent's own checks before anything runs or is written; AGENT: " + agents,
    )


def key_value(name: str) -> Callable[[str], tuple[str, Any]]:
    """An argparse type: ``KEY=VALUE`` with VALUE read as (safe, bounded) YAML."""

    def parse(text: str) -> tuple[str, Any]:
        key, sep, value = text.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}; allowed: KEY=VALUE")
        from uavrl.core.errors import short_repr
        from uavrl.core.safe_yaml import load_text

        try:
            parsed = load_text(value, name, key)
        except ConfigError:
            raise argparse.ArgumentTypeError(
                f"{name} = {short_repr(text)}; allowed: KEY=VALUE, VALUE in YAML (no aliases beyond a "
                "small bound, no duplicate keys)"
            ) from None
        if isinstance(parsed, str):  # YAML 1.1 reads 3e5 as a string; a number was meant
            with contextlib.suppress(ValueError):
                parsed = float(parsed)
        return key, parsed

    return parse


def seed_list(text: str) -> list[int]:
    """An argparse type: distinct integers >= 0 separated by commas (``--seeds``)."""
    try:
        seeds = [int(s) for s in text.split(",") if s.strip() != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds = {text!r}; allowed: integers >= 0 separated by commas"
        ) from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(
            f"--seeds = {text!r}; allowed: distinct integers >= 0 separated by commas"
        )
    return seeds


def names(text: str) -> list[str]:
    """An argparse type: names separated by commas."""
    found = [t.strip() for t in text.split(",") if t.strip()]
    if not found:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: names separated by commas")
    return found


def add_config_args(p: argparse.ArgumentParser) -> None:
    """``--preset``, ``--config`` and ``--override`` (a scenario's config)."""
    p.add_argument(
        "--preset",
        help="config preset: paper, suburban, urban, dense-urban, highrise-urban, realistic-power, "
        "urban-3gpp, city-suburban, city-urban, city-dense-urban, city-highrise-urban (default paper)",
    )
    p.add_argument("--config", type=path_arg, help="a YAML config file (may name a preset)")
    p.add_argument(
        "--override",
        "-o",
        action="append",
        default=[],
        type=key_value("--override"),
        metavar="SECTION.FIELD=VALUE",
        help="change one config field, e.g. -o channel.rate_threshold_bps=2400 (repeatable)",
    )


def resolve_config(args: argparse.Namespace) -> Any:
    """The :class:`uavrl.core.config.Config` the config flags name."""
    from uavrl.core.config import load_yaml, preset

    base = load_yaml(args.config) if args.config else preset(args.preset or "paper")
    return base.with_overrides(dict(args.override))


def budget_args(p: argparse.ArgumentParser, defaults: bool = True) -> None:
    """``--episodes``, ``--eval-episodes``, ``--eval-every``, ``--checkpoint-every``."""
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=1000 if defaults else None,
        help="training episodes (default 1000; the paper: 10000)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int_at_least(0, "--eval-episodes"),
        default=10 if defaults else None,
        help="greedy evaluation episodes (default 10)",
    )
    p.add_argument(
        "--eval-every",
        type=int_at_least(0, "--eval-every"),
        default=0 if defaults else None,
        help="evaluate every N training episodes (default 0: at the end only)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int_at_least(0, "--checkpoint-every"),
        default=500 if defaults else None,
        help="checkpoint every N episodes, for --resume (default 500; 0 never)",
    )


def torch_args(p: argparse.ArgumentParser) -> None:
    """``--device`` and ``--torch-threads``."""
    p.add_argument(
        "--device",
        choices=["cpu", "cuda", "auto"],
        default="cpu",
        help="torch device of torch agents (dqn, ppo, custom ones that declare 'device'); auto: cuda "
        "when available (default cpu; recorded in run.json)",
    )
    p.add_argument(
        "--torch-threads",
        type=int_at_least(1, "--torch-threads"),
        help="torch.set_num_threads for the run, any agent (default: torch's own in this process, 1 "
        "in --jobs workers; recorded in run.json)",
    )


def isolation_args(p: argparse.ArgumentParser) -> None:
    """``--isolation``: where a learning-track agent's training world lives."""
    p.add_argument(
        "--isolation",
        choices=["frame", "process"],
        default="frame",
        help="a learning-track agent's training world: in its env view's frame in this process "
        "(default), or in a child process, so the agent's process holds no world (the same "
        "episodes, one pipe round trip per call; docs/tracks.md; recorded in run.json)",
    )


def check_device(device: str) -> None:
    """Refuse --device cuda where torch sees no GPU, before anything is written."""
    from uavrl.agents.devices import resolve_device

    resolve_device(device)


def dir_args(p: argparse.ArgumentParser, what: str = "runs") -> None:
    """``--resume [DIR]``, ``--overwrite`` and ``--extend N``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=False,
        type=path_arg,
        metavar="DIR",
        help=f"continue unfinished {what} from their last checkpoint; with DIR, everything is read from "
        "the runs' own run_spec.json (arguments also given must agree with it)",
    )
    g.add_argument("--overwrite", action="store_true", help="replace existing run directories")
    p.add_argument(
        "--extend",
        type=int_at_least(1, "--extend"),
        metavar="N",
        help="with --resume: continue finished runs to N training episodes in total",
    )


def missing(flag: str, what: str) -> UavrlError:
    """The error of a flag that is needed and was not given: ``--out is missing: <what>``."""
    return UavrlError(f"{flag} is missing: {what}")


def execute(args: argparse.Namespace) -> int:
    """Run the parsed command; the project's errors become one line on stderr and their status.

    An interrupted run (Ctrl-C) says where its checkpoint is and, where the command set
    ``args.resume_command``, the one command that resumes it.
    """
    if hasattr(sys.stdout, "reconfigure"):  # a log file shows stdout and the progress lines in order
        sys.stdout.reconfigure(line_buffering=True)
    try:
        return int(args.func(args) or 0)
    except UavrlError as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        label = getattr(exc, "label", "error")
        if label == "interrupted" and getattr(args, "resume_command", None):
            message += f"; resume with: {args.resume_command}"
        print(f"uavrl {args.command}: {label}: {message}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        resume = getattr(args, "resume_command", None)
        tail = f"; what was checkpointed is kept; resume with: {resume}" if resume else ""
        print(f"uavrl {args.command}: interrupted{tail}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader stopped early (uavrl tasks | head): no traceback
        import os

        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a full or read-only disk, stdout on /dev/full: one line, no traceback
        import os

        where = f" ({exc.filename})" if exc.filename else ""
        with contextlib.suppress(OSError, ValueError):  # nothing more to stdout, which may be the cause
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print(
            f"uavrl {args.command}: error: a write failed: {exc.strerror or exc}{where}; free space or "
            "fix the permissions, then run the command again (what was complete is kept)",
            file=sys.stderr,
        )
        return 1


def standalone(command: ModuleType, argv: Sequence[str] | None = None) -> int:
    """One subcommand run on its own (``python -m`` of an older entry point): the same parser and
    dispatch as ``uavrl <NAME>``."""
    parser = Parser(prog="uavrl")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    command.add_parser(sub)
    given = [command.NAME, *(sys.argv[1:] if argv is None else argv)]
    try:
        args = parser.parse_args(given)
    except SystemExit as exc:  # --help, or argparse's one-line error: its status, as a return value
        return int(exc.code or 0)
    args.argv = given
    return execute(args)
