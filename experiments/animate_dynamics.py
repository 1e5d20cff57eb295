"""Pictures of a dynamic task over one episode: a GIF and a strip of frames.

    python -m uavrl.experiments.animate_dynamics --task disaster --policy greedy --out docs/dynamics

writes ``<out>/<task>-<policy>.gif`` (matplotlib's ``pillow`` writer) and ``<task>-<policy>.png``
(four frames side by side): the walking UEs (filled when served), the TBSs (dashed when down),
the UAVs' areas (growing after an aftershock), the UAVs and their trails.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from uavrl.agents import registry
from uavrl.experiments.dynamics_compare import PlacementAgent, task_config

from uavrl.animate import record_frames, write_gif, write_strip
from uavrl.dynamic_tasks import DYNAMIC_TASKS
from uavrl.grid import HOVER
from uavrl.simulator import Simulator


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="disaster", choices=list(DYNAMIC_TASKS))
    parser.add_argument("--policy", default="greedy", choices=["greedy", "mec_hover", "hover"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=25, help="a frame every this many steps")
    parser.add_argument("--out", type=Path, default=Path("runs/dynamics"))
    args = parser.parse_args(argv)
    sim = Simulator(task_config(args.task, args.seed), 0, record_trajectory=False)
    if args.policy == "greedy":
        agent = registry.make("greedy", sim, {}, args.seed)

        def policy(s: Simulator) -> np.ndarray:
            return agent.act(agent.observe(s), s)
    elif args.policy == "mec_hover":
        from uavrl.agents.baselines import MECHoverAgent

        policy = PlacementAgent(MECHoverAgent.plan_targets(sim)).act
    else:

        def policy(s: Simulator) -> np.ndarray:
            return np.full(s.n_uavs, HOVER, dtype=np.int64)

    frames = record_frames(sim, policy, seed=args.seed, every=args.every)
    stem = args.out / f"{args.task}-{args.policy}"
    write_gif(frames, stem.with_suffix(".gif"))
    write_strip(frames, stem.with_suffix(".png"))
    print(f"{len(frames)} frames over {frames[-1].time_s:.0f} s: {stem}.gif, {stem}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
