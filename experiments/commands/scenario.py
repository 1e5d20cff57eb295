"""``uavrl scenario``: build a scenario, print its clusters and sweep, draw its map (Fig. 7)."""

from __future__ import annotations

import argparse
from typing import Any

from uavrl.experiments.commands.common import add_config_args, int_at_least, path_arg, resolve_config

NAME = "scenario"
HELP = "build a scenario, print its clusters and sweep, draw its map"


def add_parser(sub: Any) -> None:
    """Add ``scenario`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Place TBSs and UEs, sweep, cluster; print the unserved UEs, the "
        "clusters (sizes, enclosing radii) and the sweep length (the paper's Fig. 7).",
    )
    add_config_args(p)
    p.add_argument("--seed", type=int_at_least(0, "--seed"), default=0, help="UE layout seed (default 0)")
    p.add_argument("--load", type=path_arg, help="a scenario file (.npz) instead of generating one")
    p.add_argument("--out", type=path_arg, help="write the map to this PNG")
    p.add_argument("--save", type=path_arg, help="save the scenario to this .npz")
    p.add_argument(
        "--backhaul",
        choices=("uma-av", "umi-av", "rma-av"),
        help="also print each UAV area centre's backhaul SNR from its best working TBS at the lowest "
        "and highest altitude, by TR 36.777 Annex B (UMa-AV, UMi-AV, RMa-AV), and its outage: the "
        "probability of an SNR below --backhaul-snr-db under the annex's LoS draw and shadowing "
        "(Table B-3's height-dependent sigma)",
    )
    p.add_argument(
        "--backhaul-snr-db",
        type=float,
        default=0.0,
        help="SNR threshold (dB) of the backhaul outage that --backhaul prints (default 0)",
    )
    p.set_defaults(func=run)


def _metres(value: float) -> str:
    return "unbounded" if value == float("inf") else f"{value:.0f}"


def run(args: argparse.Namespace) -> int:
    """Print the scenario's deployment; write its map and file when asked."""
    from uavrl.core.io import check_output_file
    from uavrl.viz.render import save_map
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.reach import channel_lines, uav_reach
    from uavrl.world.scenario import load_scenario, make_scenario

    # output paths are checked before any work, so a bad one costs nothing and replaces nothing
    if args.out:
        check_output_file("--out", args.out)
    if args.save:
        check_output_file("--save", args.save)
    scenario = load_scenario(args.load) if args.load else make_scenario(resolve_config(args), args.seed)
    dep = plan_deployment(scenario)
    cs = scenario.connection_state()
    print(
        f"UEs: {scenario.n_users}; served by a working TBS: {int(cs.sum())}; unserved (cs_m = 0): "
        f"{int((cs == 0).sum())}; discovered by the sweep: {dep.n_targets}"
    )
    sw = dep.sweep
    print(
        f"zigzag sweep at {sw.altitude_m:.0f} m: swath half-width {sw.swath_half_width_m:.0f} m, line "
        f"spacing {sw.line_spacing_m:.0f} m, length {sw.length_m / 1000:.2f} km, flight time "
        f"{sw.flight_time_s / 60:.1f} min at {scenario.config.uav.speed_mps:g} m/s"
    )
    cfg = scenario.config
    threshold = cfg.clustering.threshold_m or cfg.uav.coverage_m
    count = ""
    if cfg.clustering.n_uavs and cfg.clustering.method == "birch":
        from uavrl.world.clustering import birch_fit

        _, used = birch_fit(
            dep.targets_xy_m, threshold, cfg.clustering.branching_factor, cfg.clustering.n_uavs
        )
        count = f", final clustering to n_uavs = {cfg.clustering.n_uavs}"
        if used != threshold:
            count += f"; threshold lowered to {used:g} m for enough subclusters"
    print(
        f"BIRCH clusters (threshold {threshold:g} m{count}): "
        f"{len(dep.circles)} -> {dep.n_uavs} UAVs ({dep.association} association)"
    )
    for line in channel_lines(cfg):
        print(line)
    low, high = cfg.uav.altitude_min_m, cfg.uav.altitude_max_m
    print(
        "UAV reach (horizontal, no interference): altitude_m  geometric_m  edge_path_loss_db  "
        "edge_snr_db  rate_limit_m (1 UE)"
    )
    for h in sorted({low, (low + high) / 2, high}):
        r = uav_reach(cfg, h)
        print(
            f"{'':41s}{h:10.0f} {r.geometric_m:12.0f} {r.edge_path_loss_db:18.1f} {r.edge_snr_db:12.1f}  "
            f"{_metres(r.rate_limited_m):>12s}"
        )
    print(
        f"cluster  UEs  centre_x_m  centre_y_m  enclosing_radius_m  uav_reach_m  coverable   "
        f"(reach at {low:g} m with the cluster's UEs sharing the UAV)"
    )
    sizes = [int((dep.target_group == c).sum()) for c in range(len(dep.circles))]
    oversized = set(dep.oversized.tolist())
    for c, ((x, y, r), k) in enumerate(zip(dep.circles, sizes)):
        reach = uav_reach(cfg, low, users_sharing=max(k, 1)).reach_m
        ok = "no (wider than the reach)" if c in oversized else "yes"
        print(f"{'C' + str(c):>7s} {k:4d} {x:11.0f} {y:11.0f} {r:19.0f} {_metres(reach):>12s}  {ok}")
    print(
        f"reach of a UAV at its lowest altitude: {dep.reach_m:.0f} m; clusters wider than it: "
        f"{len(dep.oversized)}"
    )
    if args.backhaul:
        _backhaul_lines(dep, args.backhaul, args.backhaul_snr_db)
    if args.out:
        save_map(
            dep, args.out, title=f"{args.preset or 'paper'} seed {args.seed}: {len(dep.circles)} clusters"
        )
        print(f"map written to {args.out}")
    if args.save:
        scenario.save(args.save)
        print(f"scenario written to {args.save}")
    return 0


def _backhaul_lines(dep: Any, model: str, threshold_db: float) -> None:
    """Each UAV area centre's backhaul SNR (TR 36.777) at the lowest and highest altitude, and the
    probability that the shadowed link is below ``threshold_db``."""
    import numpy as np

    from uavrl.radio.backhaul import backhaul_outage, backhaul_snr_db

    scenario = dep.scenario
    cfg = scenario.config
    cols = []  # computed before anything is printed: a range error leaves no half table
    for h in _levels(cfg):
        xyz = np.column_stack([dep.area_xy_m, np.full(len(dep.area_xy_m), h)])
        snr, tbs = backhaul_snr_db(cfg, model, scenario.tbs_xy_m, scenario.tbs_working, xyz)
        out = backhaul_outage(cfg, model, scenario.tbs_xy_m, scenario.tbs_working, xyz, threshold_db)
        cols.append((snr, tbs, out))
    band = cfg.channel.bandwidth_hz
    print(
        f"backhaul by TR 36.777 {model.upper()} (best working TBS, mean SNR over {band:g} Hz; "
        f"P(SNR < {threshold_db:g} dB) with the annex's LoS draw and shadowing):"
    )
    print(
        "  UAV  centre_x_m  centre_y_m  " + "  ".join(f"SNR at {h:g} m (TBS) P(outage)" for h in _levels(cfg))
    )
    for n, (x, y) in enumerate(dep.area_xy_m):
        cells = "  ".join(f"{snr[n]:10.1f} dB ({tbs[n]}) {out[n]:.3f}" for snr, tbs, out in cols)
        print(f"  U{n:<3d} {x:10.0f}  {y:10.0f}  {cells}")


def _levels(cfg: Any) -> tuple[float, float]:
    return (cfg.uav.altitude_min_m, cfg.uav.altitude_max_m)
