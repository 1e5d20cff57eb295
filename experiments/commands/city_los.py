"""``uavrl city-los``: the P.1410 city's LoS probability against elevation beside Al-Hourani's
sigmoid, for his four environments (a figure and a table)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import path_arg

from uavrl.core.io import atomic_path

NAME = "city-los"
HELP = "LoS vs elevation in procedural P.1410 cities beside Al-Hourani's sigmoid"


def add_parser(sub: Any) -> None:
    """Add ``city-los`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Draw a city per Al-Hourani environment from ITU-R P.1410's (alpha, beta, gamma), "
        "cast random ground-to-air links through it (a street-level UE at 1.5 m, a UAV at 100-500 m), "
        "and print and plot the LoS fraction per 5-degree elevation bin beside the sigmoid with "
        "Al-Hourani's (a, b), the sigmoid fitted to the city, and ITU-R P.1410's closed form "
        "averaged over the same elevations and altitudes.",
    )
    p.add_argument("--links", type=int, default=20000, help="links per environment (default 20000)")
    p.add_argument("--seed", type=int, default=1, help="seed of the cities and the links (default 1)")
    p.add_argument(
        "--placement",
        choices=("street", "crossing"),
        default="street",
        help="where the UEs stand: uniform over the streets (default) or at street-crossing centres",
    )
    p.add_argument(
        "--figure", type=path_arg, default=None, help="write the figure here (PNG), e.g. docs/city-los.png"
    )
    p.set_defaults(func=run)


def city_los_table(links: int, seed: int, placement: str = "street") -> tuple[list[str], dict[str, Any]]:
    """The table's lines and the curves (name -> centres, fraction, counts, fitted a, b)."""
    import numpy as np

    from uavrl.radio import city

    edges = np.arange(5.0, 95.0, 5.0)
    lines = [
        "| environment | alpha | beta (/km^2) | gamma (m) | Al-Hourani a, b | RMS city - sigmoid "
        "| max gap | fitted a, b | RMS city - fit | RMS closed form - sigmoid | RMS city - closed form |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    curves: dict[str, Any] = {}
    for name, env in city.ENVIRONMENTS.items():
        c, f, n = city.empirical_los_curve(env, links, seed, edges, placement=placement)
        ref = city.al_hourani_los(c, env.a, env.b)
        a, b = city.fit_sigmoid(c, f, n)
        cf = city.p1410_los_curve(env, links, seed, edges)
        curves[name] = (c, f, n, a, b, cf)
        lines.append(
            f"| {name} | {env.alpha:g} | {env.beta:g} | {env.gamma_m:g} | {env.a:g}, {env.b:g} "
            f"| {city.rms(f, ref):.3f} | {np.max(np.abs(f - ref)):.3f} | {a:.2f}, {b:.3f} "
            f"| {city.rms(f, city.al_hourani_los(c, a, b)):.3f} | {city.rms(cf, ref):.3f} "
            f"| {city.rms(f, cf):.3f} |"
        )
    return lines, curves


def run(args: argparse.Namespace) -> int:
    """Print the table; write the figure when asked."""
    from uavrl.core.errors import ConfigError

    if args.links < 100:
        raise ConfigError("--links", args.links, "an integer >= 100")
    lines, curves = city_los_table(args.links, args.seed, args.placement)
    print("\n".join(lines))
    if args.figure is not None:
        _figure(curves, args.figure)
        print(f"wrote {args.figure}")
    return 0


def _figure(curves: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from uavrl.radio import city

    theta = np.linspace(0.0, 90.0, 181)
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    for k, (name, (c, f, _n, a, b, cf)) in enumerate(curves.items()):
        env = city.ENVIRONMENTS[name]
        color = f"C{k}"
        ax.plot(theta, city.al_hourani_los(theta, env.a, env.b), color=color, label=f"{name}: Al-Hourani")
        ax.plot(c, f, "o", color=color, ms=4, label=f"{name}: P.1410 city (geometry)")
        ax.plot(theta, city.al_hourani_los(theta, a, b), ":", color=color, lw=1)
        ax.plot(c, cf, "x--", color=color, ms=4, lw=0.8, label=f"{name}: P.1410 closed form")
    ax.set_xlabel("elevation angle (degrees)")
    ax.set_ylabel("P(LoS)")
    ax.set_xlim(0, 90)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(
        "LoS: P.1410 cities (o), P.1410 closed form (x), Al-Hourani's sigmoid (line; dotted: fit)",
        fontsize=9,
    )
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    fig.tight_layout()
    with atomic_path(path) as tmp:  # a kill mid-write leaves the old figure whole
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
