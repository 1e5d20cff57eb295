"""What the training barrier costs a batched learner: ``ppo_batch`` trained on the simulator and on
its env view (:mod:`uavrl.agents.env_view`, the world behind a generator, the agent's code sealed),
timed in the same interleaved rounds.

``python -m uavrl.experiments.bench_view [--rounds R] [--joint-steps S]`` prints, in UAV
transitions per second at paper scale (the ``paper`` preset, B = 64 copies, the learner's
defaults), the median of each over the rounds and the ratio view / simulator per round, for the
learner training (rollout and update) and for its batch alone (random actions, each step with the
``ego`` observation: where the view's per-call cost would show most). The machine may be shared:
read the ratios, each of one round.

First it prints what one call through the view costs (:func:`per_call_us`): the view's line to its
world (a generator resumed with the request, :class:`uavrl.agents.env_view._Handle`) answering an
operation that does nothing, sealed, beside a plain Python call of the same operation, each the
median of 5 rounds of 200,000 calls.
"""

from __future__ import annotations

import contextlib
import functools
import time
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.agents.env_view import _Handle

from uavrl.core import guard
from uavrl.core.config import preset
from uavrl.core.guard import sealed
from uavrl.engine.simulator import Simulator

N_ENVS = 64


def per_call_us(calls: int = 200_000, rounds: int = 5) -> dict[str, float]:
    """Microseconds per call of an operation that does nothing: through a view's line to its
    world, sealed (``view``), and as a plain Python call (``plain``); the median of ``rounds``."""

    def nothing(world: Any) -> None:
        return None

    handle = _Handle(lambda: None, {"nothing": nothing})
    world = None
    out: dict[str, list[float]] = {"view": [], "plain": []}
    for _ in range(rounds):
        with sealed():
            t0 = time.perf_counter()
            for _ in range(calls):
                handle("nothing")
            out["view"].append(1e6 * (time.perf_counter() - t0) / calls)
        t0 = time.perf_counter()
        for _ in range(calls):
            nothing(world)
        out["plain"].append(1e6 * (time.perf_counter() - t0) / calls)
    return {k: float(np.median(v)) for k, v in out.items()}


def _rate(agent: Any, joint_steps: int, seal: bool, check: bool = False) -> float:
    """UAV transitions/s of ``agent``'s collect steps over at least ``joint_steps`` joint steps
    (``check``: each followed by its tripwire, as :meth:`Agent.train` runs it)."""
    per_collect = int(agent.params["rollout_steps"])
    done, t0 = 0, time.perf_counter()
    while done < joint_steps:
        if seal:
            with sealed():
                agent.collect()
                if check:
                    guard.check(agent, "a collect step")
        else:
            agent.collect()
        done += per_collect
    return done * int(agent.batch.n_uavs_each.sum()) / (time.perf_counter() - t0)


def _step_rate(batch: Any, actions: np.ndarray, seal: bool) -> float:
    """UAV transitions/s of the batch's steps with the ``ego`` observation (no learner)."""
    t0 = time.perf_counter()
    with sealed() if seal else contextlib.nullcontext():
        for a in actions:
            batch.step(a)
            batch.observations("ego")
    return len(actions) * int(batch.n_uavs_each.sum()) / (time.perf_counter() - t0)


def run(rounds: int = 5, joint_steps: int = 128) -> dict[str, Any]:
    """Interleaved rounds: ppo_batch on the simulator, then on its env view; the rates and ratios."""
    cfg = preset("paper")
    params = {"n_envs": N_ENVS}
    direct = registry.make_direct("ppo_batch", Simulator(cfg, 0, record_trajectory=False), params, 0)
    build = functools.partial(Simulator, cfg, 0, record_trajectory=False)
    viewed, _ = registry.make_for_training("ppo_batch", build, params, 0)
    for agent in (direct, viewed):
        agent.plan(10**6)
        agent.learn(1)  # builds the batch and compiles
    batches = {"simulator": direct.batch, "view": viewed.batch}  # the learners' own batches
    actions = np.random.default_rng(0).integers(0, 7, (4 * joint_steps, N_ENVS, direct.batch.n_uavs))
    rates: dict[str, list[float]] = {"simulator": [], "view": [], "step simulator": [], "step view": []}
    for r in range(rounds):
        first_view = r % 2 == 1  # alternate the order: a drift in the machine's speed cancels
        for name in ("view", "simulator") if first_view else ("simulator", "view"):
            agent = viewed if name == "view" else direct
            rates[name].append(_rate(agent, joint_steps, seal=name == "view"))
            rates[f"step {name}"].append(_step_rate(batches[name], actions, seal=name == "view"))
    ratios = [v / s for v, s in zip(rates["view"], rates["simulator"])]
    step_ratios = [v / s for v, s in zip(rates["step view"], rates["step simulator"])]
    return {
        "rates": rates,
        "median": {k: float(np.median(v)) for k, v in rates.items()},
        "ratios": ratios,
        "median_ratio": float(np.median(ratios)),
        "step_ratios": step_ratios,
        "median_step_ratio": float(np.median(step_ratios)),
    }


def run_tripwire(rounds: int = 5, joint_steps: int = 128) -> dict[str, Any]:
    """Interleaved rounds of ``ppo_batch`` on its view, sealed, its collect steps with and without
    the tripwire's check after each (:func:`uavrl.core.guard.check`); the rates and ratios."""
    build = functools.partial(Simulator, preset("paper"), 0, record_trajectory=False)
    agent, _ = registry.make_for_training("ppo_batch", build, {"n_envs": N_ENVS}, 0)
    agent.plan(10**6)
    agent.learn(1)  # builds the batch and compiles
    rates: dict[str, list[float]] = {"checked": [], "unchecked": []}
    for r in range(rounds):
        for name in ("unchecked", "checked") if r % 2 else ("checked", "unchecked"):
            rates[name].append(_rate(agent, joint_steps, seal=True, check=name == "checked"))
    ratios = [c / u for c, u in zip(rates["checked"], rates["unchecked"])]
    return {"rates": rates, "ratios": ratios, "median_ratio": float(np.median(ratios))}


def main(argv: list[str] | None = None) -> None:
    """Print the rates and ratios (one line each)."""
    from uavrl.experiments.commands.common import Parser, int_at_least

    parser = Parser(prog="python -m uavrl.experiments.bench_view", description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int_at_least(1, "--rounds", 1000), default=5)
    parser.add_argument("--joint-steps", type=int_at_least(1, "--joint-steps"), default=128)
    parser.add_argument(
        "--tripwire",
        action="store_true",
        help="instead: ppo_batch's collect steps with and without the tripwire",
    )
    args = parser.parse_args(argv)
    if args.tripwire:
        out = run_tripwire(max(1, args.rounds), max(1, args.joint_steps))
        for name, values in out["rates"].items():
            print(
                f"ppo_batch on its view, {name}: "
                + ", ".join(f"{v:,.0f}" for v in values)
                + " UAV transitions/s"
            )
        shown = ", ".join(f"{x:.3f}" for x in out["ratios"])
        print(f"checked / unchecked: median {out['median_ratio']:.3f} (per round: {shown})")
        return
    call = per_call_us()
    print(
        f"one call through the view (a generator resume, sealed): {call['view']:.2f} us; a plain "
        f"Python call of the same operation: {call['plain']:.2f} us (median of 5 rounds of 200,000)"
    )
    out = run(args.rounds, args.joint_steps)
    for name, values in out["rates"].items():
        shown = ", ".join(f"{v:,.0f}" for v in values)
        what = f"the batch alone, {name[5:]}" if name.startswith("step ") else f"ppo_batch on the {name}"
        print(f"{what}: median {out['median'][name]:,.0f} UAV transitions/s ({shown})")
    for key, label in (("ratios", "ppo_batch"), ("step_ratios", "the batch alone")):
        median = out["median_ratio" if key == "ratios" else "median_step_ratio"]
        shown = ", ".join(f"{x:.3f}" for x in out[key])
        print(f"{label}, view / simulator: median {median:.3f} (per round: {shown})")


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
