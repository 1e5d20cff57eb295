"""Every way a batch is built (the faces' build_batch and task_batch, a learner's for_training)
refuses a count of copies that is not an integer from 1 to MAX_ENVS in one ConfigError naming
it, before any copy is built (a huge count is refused instead of filling the memory)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavrl.core.errors import ConfigError
from uavrl.engine.batched import MAX_ENVS, BatchedSimulator, check_n_envs
from uavrl.engine.simulator import Simulator
from uavrl.envs.common import build_batch, task_batch

BAD = [0, -1, math.nan, math.inf, -math.inf, 2.5, MAX_ENVS + 1, 10**12, 10**400, "4", "", None, True, [2]]
BUILDERS = {
    "build_batch": lambda v: build_batch(v, final_modes=("position",)),
    "task_batch": lambda v: task_batch(v, "paper-v1", final_modes=("position",)),
    "for_training": lambda v: BatchedSimulator.for_training(Simulator(), v, field="agents.x.n_envs"),
}


@pytest.mark.parametrize("builder", sorted(BUILDERS))
@pytest.mark.parametrize("value", BAD, ids=repr)
def test_every_builder_refuses_every_bad_count(builder, value):
    with pytest.raises(ConfigError, match="n_envs") as exc:
        BUILDERS[builder](value)
    assert f"1 to {MAX_ENVS}" in str(exc.value) and len(str(exc.value).splitlines()) == 1


@pytest.mark.parametrize("value", [1, 3, 3.0, np.int64(2), MAX_ENVS])
def test_an_integral_count_is_taken(value):
    assert check_n_envs(value) == int(value)
