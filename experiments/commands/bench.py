"""``uavrl bench``: the fast path timed beside the reference (``docs/benchmarks.md``), or with
``--batched`` the batched simulator and the spatial backend (``docs/benchmarks-batched.md``), or with
``--learners`` the batched learners' training throughput (``docs/benchmarks-learners.md``), or with
``--worlds`` every world batched beside one deployment at a time (``docs/benchmarks-batched-worlds.md``),
or with ``--single`` the single step beside the code before the batch-first engine and beside the
code before the channel options (printed)."""

from __future__ import annotations

import argparse
from typing import Any

from uavrl.experiments.commands.common import path_arg

NAME = "bench"
HELP = "time the fast path against the reference; write docs/benchmarks.md"


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Network evaluation and simulator step, fast vs reference in the "
        "same run; full tabular training; SB3 env share; scaling in UEs and UAVs.",
    )
    p.add_argument("--quick", action="store_true", help="smaller measurements (for a smoke test)")
    p.add_argument(
        "--out", type=path_arg, help="default docs/benchmarks.md (runs/bench-quick.md with --quick)"
    )
    mode = p.add_mutually_exclusive_group()  # one measurement a command: two would run only the first
    mode.add_argument(
        "--batched",
        action="store_true",
        help="instead: the batched simulator and the spatial backend, each beside its baseline "
        "(docs/benchmarks-batched.md)",
    )
    mode.add_argument(
        "--channels",
        action="store_true",
        help="instead: only the step with each channel model beside the paper's (printed; "
        "written to --out if given)",
    )
    mode.add_argument(
        "--learners",
        action="store_true",
        help="instead: the batched learners' training throughput beside the simulator alone, "
        "the earlier MAPPO and SB3 PPO (docs/benchmarks-learners.md)",
    )
    mode.add_argument(
        "--single",
        action="store_true",
        help="instead: only the single step (B = 1) beside the code before the batch-first engine "
        "and beside the code before the channel options (what they cost while off), each "
        "alternated round by round (printed; written to --out if given)",
    )
    mode.add_argument(
        "--worlds",
        action="store_true",
        help="instead: every world batched (walking users, aftershocks, energy, a layout per "
        "episode) beside one deployment at a time (docs/benchmarks-batched-worlds.md)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the measurements and write the page."""
    from uavrl.core.io import check_output_file

    if args.out:  # every mode: refused before minutes of measurement, not when the page is written
        check_output_file("--out", args.out)
    if args.channels:
        from uavrl.experiments.bench_channels import channel_section

        return _section_page(args, "channels", "the step with each channel model", channel_section)
    if args.learners:
        from uavrl.experiments.bench_learners import run_learner_bench

        run_learner_bench(quick=args.quick, out=args.out)
        return 0
    if args.single:
        from uavrl.experiments.bench import OPTIONS_LABEL, PRE_OPTIONS, bench_single, single_lines

        def single_section(quick: bool) -> list[str]:
            before_options = single_lines(bench_single(quick, PRE_OPTIONS), OPTIONS_LABEL)
            return single_lines(bench_single(quick)) + before_options

        return _section_page(args, "single", "the single step beside the pre-change code", single_section)
    if args.worlds:
        from uavrl.experiments.bench_worlds import run_worlds_bench

        run_worlds_bench(quick=args.quick, out=args.out)
        return 0
    if args.batched:
        from uavrl.experiments.bench_batched import run_batched_bench

        run_batched_bench(quick=args.quick, out=args.out)
        return 0
    from uavrl.experiments.bench import run_bench

    run_bench(quick=args.quick, out=args.out)
    return 0


def _section_page(args: argparse.Namespace, flag: str, title: str, section: Any) -> int:
    """One section of the bench (``section(quick) -> lines``) under a page head, printed and
    written to ``--out`` where given."""
    import time

    from uavrl.experiments.bench import load_now, load_sentence, machine

    from uavrl.core.io import atomic_write_text, check_output_file

    if args.out:
        check_output_file("--out", args.out)
    load_start = load_now()
    body = section(args.quick)
    head = [
        f"# Benchmarks: {title}",
        "",
        f"Written by `uavrl bench --{flag}{' --quick' if args.quick else ''}` on "
        f"{time.strftime('%Y-%m-%d')}. Machine: {machine()}. " + load_sentence(load_start, load_now()),
        "",
    ]
    text = "\n".join(head + body)
    print(text)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    return 0
