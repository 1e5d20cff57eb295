"""The dynamic tasks: the disaster moves (docs/dynamics.md).

Every task is the ``paper-voice`` task (rate_th 4.75 kbit/s, the lowest AMR voice mode, so the
radio binds) with one step lasting 4 s: a 20 m move at 5 m/s, so an episode of 300 steps is 20
simulated minutes, long enough for walking users to cross a UAV's reach (~1 km at 1 m/s) and for
the battery to bind. On these a fixed placement cannot be the answer:

- ``mobile``: the survivors walk (random waypoint, 0.5-1.5 m/s, pauses up to 30 s);
- ``aftershock``: TBS 1 fails at 300 s and TBS 2 at 700 s; their UEs become targets of the
  nearest UAVs, whose areas grow (``aftershock.response = extend``);
- ``energy``: a 180 kJ battery (Zeng, Xu and Zhang's rotary-wing model): hovering all 20 minutes
  needs 208 kJ, cruising at 5 m/s 178 kJ, so a UAV that hovers where it serves best runs dry
  at step 259 and one that keeps moving can last;
- ``disaster``: all of them, with group mobility (survivor groups walking to shelters, rescue
  teams patrolling between them) and Poisson aftershocks (one per 10 minutes on average).

Version 2 of ``mobile`` (:data:`MOBILE_V2`): the survivors walk in groups to the nearest assembly
point and stay (an evacuation), on ``mobile-v1``'s standard split's layouts.

Version 2 of ``energy`` and ``disaster`` (:data:`V2`): the battery also pays the kinetic energy of
every change of velocity (``rotary_wing_accel``, :mod:`uavrl.energy`), so holding a position by
moving back and forth costs more than hovering instead of less, and the UAVs have one speed:
``uav.speed_mps`` = 5 m/s, the 20 m per 4 s step they fly (version 1 keeps 20 m/s there, used
only for the discovery sweep's flight time). Version 1 stays registered under its hash.
"""

from __future__ import annotations

from typing import Any

STEP_S = 4.0
"""Seconds per step in the dynamic tasks (a 20 m move at 5 m/s)."""

BATTERY_J = 180_000.0
"""The dynamic tasks' battery (J): between cruising (178 kJ) and hovering (208 kJ) for 300 steps."""

_BASE = {"channel.rate_threshold_bps": 4750.0, "world.step_duration_s": STEP_S}
_MOBILE = {"mobility.user_model": "random_waypoint"}
_AFTERSHOCK = {
    "aftershock.aftershock_mode": "schedule",
    "aftershock.schedule_s": [300.0, 700.0],
    "aftershock.schedule_tbs": [1, 2],
}
_ENERGY = {"energy.battery_model": "rotary_wing", "energy.battery_j": BATTERY_J}
_DISASTER = {
    "mobility.user_model": "group",
    "aftershock.aftershock_mode": "poisson",
    "aftershock.rate_per_s": 1.0 / 600.0,
    **_ENERGY,
}

DYNAMIC_TASKS: dict[str, tuple[str, dict[str, Any], str]] = {
    "mobile": ("paper-voice, 4 s steps, survivors walk (random waypoint)", _MOBILE, "coverage_final"),
    "aftershock": (
        "paper-voice, 4 s steps, TBS 1 fails at 300 s and TBS 2 at 700 s",
        _AFTERSHOCK,
        "coverage_final",
    ),
    "energy": (
        "paper-voice, 4 s steps, 180 kJ rotary-wing battery: hovering cannot last",
        _ENERGY,
        "service_time",
    ),
    "disaster": (
        "walking groups, Poisson aftershocks and the 180 kJ battery at once",
        _DISASTER,
        "service_time",
    ),
}
"""name -> (description, overrides on top of the base, metric)."""


UAV_SPEED_MPS = 20.0 / STEP_S
"""The one UAV speed of the version-2 dynamic tasks: a 20 m node per 4 s step (m/s)."""
V2: dict[str, dict[str, Any]] = {
    name: {"energy.battery_model": "rotary_wing_accel", "uav.speed_mps": UAV_SPEED_MPS}
    for name in ("energy", "disaster")
}
V2["aftershock"] = {"aftershock.schedule_s": [60.0, 240.0], **_MOBILE}
"""name -> the overrides version 2 changes on top of version 1: for ``energy`` and ``disaster`` the
acceleration term and one speed; for ``aftershock`` the two failures come early (60 s and 240 s,
steps 15 and 60, instead of 300 s and 700 s) and the survivors walk (random waypoint, as in
``mobile``), so a placement fixed at the start serves a world that has moved twice. With the early
failures alone the held reference was 0.099 above the best baseline (just below the rule's 0.10)."""
MOBILE_V2 = {"mobility.user_model": "group", "mobility.team_fraction": 0.0}
"""``mobile-v2``'s walk (an evacuation): the survivors walk in groups (reference point group
mobility, Hong et al. 1999; groups by k-means of their positions, :mod:`uavrl.world.mobility`) to
the nearest of the assembly points (``mobility.n_shelters`` = 4 uniform in every crashed TBS cell)
and stay there; no group is a patrolling rescue team (``team_fraction`` 0). A group walks at a speed
uniform in [0.5, 1.5] m/s (the pedestrian range of ``mobile-v1``, Knoblauch et al. 1996; groups of
1-4 walk at 1.26 - 0.04 k m/s at low density, Moussaid et al., PLoS ONE 5(4) e10047, 2010, Fig. 2:
0.92-1.22 m/s, inside it), so in 20 minutes a group moves up to 1.8 km, as one crowd: the
survivors end where their groups walked, a drift a UAV can follow by watching them. On
``mobile-v1`` each random-waypoint walker goes its own way in its cell, so the crowd keeps its
spread and a fixed placement lost little (the look-ahead reference, which knows the walks, was
0.098 above the best baseline on its standard split, under the headroom rule's 0.10)."""
V2["mobile"] = MOBILE_V2
V2_LAYOUTS: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "mobile": (
        (2, 3, 5, 6, 7, 9, 10, 18, 19, 20),
        (1000, 1005, 1009, 1011, 1012, 1014, 1017, 1032, 1033, 1034, 1035, 1048),
    )
}
"""name -> (training layouts, evaluation layouts) of version 2 where they are not version 1's:
``mobile-v2``'s are the standard split of ``mobile-v1`` (the layouts of 7 UAVs, the count of
layout 1000), so its own evaluation layouts are the held-out layouts its standard split scores on
and the headroom rule's two sections rest on the same 12."""
V2_DESCRIPTIONS = {
    "mobile": "paper-voice, 4 s steps, survivors walk in groups to the nearest assembly point (evacuation)",
    "energy": "; velocity changes cost their kinetic energy, one speed (5 m/s)",
    "disaster": "; velocity changes cost their kinetic energy, one speed (5 m/s)",
    "aftershock": "; the failures come early, at 60 s and 240 s, and the survivors walk",
}


V3: dict[str, dict[str, Any]] = {"disaster": {"aftershock.response": "recluster"}}
"""name -> the overrides version 3 changes on top of version 2. ``disaster``: after every aftershock
the survivors, old and new, are shared out among the UAVs again (``recluster``: BIRCH into as many
clusters as UAVs, UAVs matched to clusters by least total distance, docs/dynamics.md) instead of
each failed TBS's users joining the UAV whose area centre is nearest (``extend``). With ``extend``
one UAV takes a whole failed cell, its area grows by kilometres and every score falls together
(v2's held reference was 0.079 above the best baseline); re-partitioned, every UAV has a new cluster
to reach, so a placement fixed at the start serves a partition that no longer exists and a policy
that reacts is paid for it."""
V3_DESCRIPTIONS = {"disaster": "; after every aftershock all survivors are shared out among the UAVs again"}


V4: dict[str, dict[str, Any]] = {"disaster": {"aftershock.draw": "layout"}}
"""name -> the overrides version 4 changes on top of version 3. ``disaster``: the aftershocks are
drawn per layout and agent seed (``aftershock.draw: layout``). In v3 they came from the episode's
generator, whose seed is the evaluation episode's (the same on every layout), so every evaluation
layout saw one draw (failures at 29 s and 213 s) and the agent seeds changed only the start; a
score then rested on one aftershock history."""
V4_DESCRIPTIONS = {"disaster": "; the aftershocks drawn per layout and agent seed"}


def dynamic_overrides(name: str) -> dict[str, Any]:
    """The dotted config overrides (on the ``paper`` preset) of dynamic task ``name``."""
    return {**_BASE, **DYNAMIC_TASKS[name][1]}
