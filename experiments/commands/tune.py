"""``uavrl tune``: an agent's hyperparameters searched with Optuna on a task's training layouts
(the ``tune`` extra; :mod:`uavrl.experiments.tune` holds the study)."""

from __future__ import annotations

import argparse
from typing import Any

from uavrl.experiments.commands.common import agent_param_args, int_at_least, path_arg
from uavrl.experiments.tune import SEARCH_SPACES, VALIDATION_LAYOUTS

from uavrl.core.errors import UavrlError

NAME = "tune"
HELP = "tune an agent's hyperparameters with Optuna on a task's training layouts"

INSTALL = "pip install 'uavrl[tune]' (in a checkout: .venv/bin/pip install -e '.[tune]')"
"""The command that installs Optuna, named when it is missing."""


def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: integers >= 0 separated by commas") from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: integers >= 0 separated by commas")
    return values


def add_parser(sub: Any) -> None:
    """Add the ``tune`` subcommand to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Optuna study (TPE sampler, median pruner, SQLite or journal storage): resumable, "
        "shareable by several workers; trials.csv, best.yaml and the commands in its directory. A study "
        "keeps the budget it was created with (task, layouts, seeds, episodes, evaluation episodes, "
        "rungs, start-up trials, sampler seed): resume it with the same flags (only --trials, --timeout "
        "and --ship may change). --ship writes the best parameters with a header that states that budget.",
    )
    p.add_argument(
        "--agent",
        required=True,
        help="one of: " + ", ".join(sorted(SEARCH_SPACES)) + ", or a shipped configuration of one; "
        "NAME@FILE takes the hyperparameters the study does not search from a YAML file (or a shipped one "
        "named by its stem)",
    )
    agent_param_args(
        p, "the agent tuned: a hyperparameter the study does not search, the same in every trial"
    )
    p.add_argument("--task", help="a task of the registry (its training layouts)")
    p.add_argument("--preset", help="without --task: a config preset (default paper)")
    p.add_argument(
        "--split",
        choices=("task", "standard"),
        default="task",
        help="task: the task's own training layouts (default); standard: the standard track's training "
        "pool (a new layout every episode, as it trains there), less the validation layouts scored",
    )
    p.add_argument(
        "--layouts",
        type=_ints,
        help="UE layouts to train on (default: the task's training layouts); for a per-episode task, "
        f"the validation layouts scored (default: the last {VALIDATION_LAYOUTS} of its training layouts; "
        "it trains on the others)",
    )
    p.add_argument("--seeds", type=_ints, default=[0], help="run seeds per layout (default 0)")
    p.add_argument(
        "--trials", type=int_at_least(1, "--trials"), default=10, help="trials in the study (default 10)"
    )
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=40,
        help="training episodes per run (default 40)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int_at_least(1, "--eval-episodes"),
        default=2,
        help="greedy evaluation episodes per run and rung (default 2)",
    )
    p.add_argument(
        "--rungs",
        type=int_at_least(1, "--rungs"),
        default=3,
        help="pruning checkpoints per trial, at most --episodes (default 3)",
    )
    p.add_argument(
        "--startup-trials",
        type=int_at_least(0, "--startup-trials"),
        default=4,
        help="random trials before TPE, and trials before the pruner acts (default 4)",
    )
    p.add_argument(
        "--sampler-seed", type=int_at_least(0, "--sampler-seed"), default=0, help="TPE's seed (default 0)"
    )
    p.add_argument("--timeout", type=float, help="stop starting trials after this many seconds")
    p.add_argument("--storage", help="an Optuna storage URL, or journal:<file> (default <dir>/study.db)")
    p.add_argument("--study-dir", required=True, type=path_arg, help="the study's directory")
    p.add_argument(
        "--ship", type=path_arg, help="write the best parameters (with a header) to this YAML file"
    )
    p.add_argument("--md", type=path_arg, help="also write the study as a Markdown page here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Create or resume the study; without Optuna, one line with the command that installs it."""
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise UavrlError(f"tune needs Optuna, which is not installed; install it with {INSTALL}") from None
    from uavrl.experiments.tune import run_tune

    return run_tune(args)
