"""What the batched learners' observation and reward options cost beside the simulator's step.

``python -m uavrl.experiments.observation_cost --task paper-voice-v1``

Times, in interleaved rounds on the same batch (``--envs`` copies of the task's first training
layout, random actions drawn beforehand), the batched step alone, the step with the ``ego``
observation, with ``ego_fine`` (:mod:`uavrl.engine.ego_fine`) and with the difference rewards
(:mod:`uavrl.engine.difference`), and prints each one's UAV-steps/s (median over the rounds) and
its ratio to the step alone. Only the ratios of one run compare (a shared machine's rates move).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.simulator import N_ACTIONS
from uavrl.tasks.registry import get_task, make_simulator

PARTS = ("step", "step + ego", "step + ego_fine", "step + difference rewards")


def _time(batch: BatchedSimulator, actions: np.ndarray, part: str) -> float:
    """UAV-steps/s of ``len(actions)`` steps with ``part``'s extra work after each."""
    t0 = time.perf_counter()
    for a in actions:
        res = batch.step(a)
        if part == "step + ego":
            batch.observations("ego")
        elif part == "step + ego_fine":
            batch.observations("ego_fine")
        elif part == "step + difference rewards":
            batch.difference_rewards(res)
    return len(actions) * int(batch.n_uavs_each.sum()) / (time.perf_counter() - t0)


def measure(task_id: str, envs: int = 32, steps: int = 100, rounds: int = 3) -> dict[str, Any]:
    """{part: UAV-steps/s (median of ``rounds``)} and {part: ratio to the step alone}."""
    task = get_task(task_id)
    sim = make_simulator(task, task.train_layouts[0])
    batch = BatchedSimulator.for_training(sim, envs)
    batch.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, N_ACTIONS, (steps, batch.n_envs, batch.n_uavs))
    for part in PARTS:  # compile and warm every part first
        _time(batch, actions[:2], part)
    rates: dict[str, list[float]] = {p: [] for p in PARTS}
    for _ in range(rounds):
        for part in PARTS:
            rates[part].append(_time(batch, actions, part))
    median = {p: float(np.median(v)) for p, v in rates.items()}
    return {"rates": median, "ratios": {p: median[p] / median["step"] for p in PARTS}}


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit 0."""
    from uavrl.experiments.commands.common import Parser, int_at_least

    ap = Parser(prog="python -m uavrl.experiments.observation_cost", description=__doc__)
    ap.add_argument("--task", default="paper-voice-v1")
    ap.add_argument(
        "--envs", type=int_at_least(1, "--envs", 4096), default=32, help="copies in the batch (default 32)"
    )
    ap.add_argument(
        "--steps", type=int_at_least(1, "--steps"), default=100, help="joint steps per timing (default 100)"
    )
    ap.add_argument(
        "--rounds", type=int_at_least(1, "--rounds", 1000), default=3, help="interleaved rounds (default 3)"
    )
    args = ap.parse_args(argv)
    out = measure(args.task, args.envs, args.steps, args.rounds)
    print(f"| {args.task}, {args.envs} copies | UAV-steps/s | ratio to the step |\n|---|---|---|")
    for part in PARTS:
        print(f"| {part} | {out['rates'][part]:,.0f} | {out['ratios'][part]:.3f} |")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
