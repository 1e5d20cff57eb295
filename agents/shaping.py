"""A shaping potential read from the ``ego`` observation alone (learning track), for ``ppo_batch``.

Potential-based shaping (Ng, Harada and Russell 1999) adds F = gamma Phi(o') - Phi(o) to each
step's reward; it leaves the optimal policy unchanged, so it can only change how fast (and where
first) a learner finds it. An episode's end is terminal: Phi there is 0 (Ng et al.'s condition
for episodic tasks), so an episode's discounted shaped return is its plain return minus
Phi(o_0), whatever the policy did.

The potential, ``unserved_potential``: minus the mean distance of the UAV's own cluster's UEs not
served now, read from the ``ego`` egocentric map's channel 0 (features ``EGO_HEAD`` to
``EGO_HEAD + EGO_K**2``: per cell, those UEs over max(M_total_n, 1), clipped to 1; a UE beyond
the map on the border cell in its direction),

    Phi(o) = - sum_c m_c d_c / d_max,

with d_c the distance of cell c's centre from the map's centre cell in cells and d_max that of a
corner cell (2 sqrt(2) for the 5 x 5 map): 0 where none of its UEs is unserved or all lie under
the UAV, down to -1 where all of them lie in the corners. Moving towards its unserved UEs raises
Phi before any of them is served: the step a per-step service reward does not pay for (one-node
moves from the circle centres serve no more UEs on the pool layouts,
``docs/learners/placement-ascent-*.md``). The map is the same in ``ego`` and ``ego_fine``
(whose first features are ``ego``'s), so the potential reads both.
"""

from __future__ import annotations

import math

import torch

from uavrl.engine.ego import EGO_HEAD, EGO_K


def cell_distances(k: int = EGO_K) -> torch.Tensor:
    """(k * k,) each cell's distance from the centre cell of a k x k map (k odd; x-major order,
    as the ``ego`` map's), over a corner cell's, (k - 1) / 2 x sqrt(2) cells: 0 at the centre,
    1 at the corners."""
    half = (k - 1) / 2.0
    idx = torch.arange(k, dtype=torch.float64) - half
    dx, dy = torch.meshgrid(idx, idx, indexing="ij")  # x-major: cell (i, j) at i * k + j
    d = torch.sqrt(dx * dx + dy * dy).reshape(-1)
    return (d / (half * math.sqrt(2.0))).to(torch.float32)


_DISTANCES = cell_distances()


def unserved_potential(obs: torch.Tensor) -> torch.Tensor:
    """(...,) Phi of each UAV's ``ego`` (or ``ego_fine``) observation (..., F): minus the
    distance-weighted mass of its own cluster's unserved UEs in the map's channel 0, in [-1, 0]."""
    unserved = obs[..., EGO_HEAD : EGO_HEAD + EGO_K * EGO_K]
    return -(unserved * _DISTANCES.to(obs.dtype)).sum(dim=-1)


def shaping_term(
    obs: torch.Tensor, next_obs: torch.Tensor, done: torch.Tensor, gamma: float, coef: float
) -> torch.Tensor:
    """(...,) coef x (gamma Phi(o') (1 - done) - Phi(o)): the shaping reward of the steps from
    ``obs`` to ``next_obs`` (..., F); where the step ended its episode (``done`` 1) Phi(o') is 0
    (``next_obs`` is then the next episode's first observation)."""
    following = unserved_potential(next_obs) * (1.0 - done.to(obs.dtype))
    return coef * (gamma * following - unserved_potential(obs))
