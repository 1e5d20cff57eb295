"""The group mobility's k-means labels: the direct path gives scikit-learn's KMeans numbers."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.tasks.registry import make_simulator
from uavrl.world import kmeans
from uavrl.world.kmeans import direct_labels, estimator_labels, kmeans_labels


@pytest.fixture(scope="module")
def layouts():
    """The walking targets of two disaster layouts, and uniform and clumped random points."""
    rng = np.random.default_rng(5)
    clumps = np.concatenate([rng.normal(c, 40.0, (30, 2)) for c in rng.uniform(0, 5000, (6, 2))])
    out = [make_simulator("disaster", layout=s).deployment.targets_xy_m for s in (0, 1)]
    return out + [rng.uniform(0, 10_000, (150, 2)), clumps, np.round(clumps / 20.0) * 20.0]


def test_direct_labels_equal_the_estimators_over_many_seeds(layouts):
    for xy in layouts:
        for groups in (2, 5, 8):
            for seed in range(0, 2**31 - 1, 2**31 // 23):
                assert np.array_equal(direct_labels(xy, groups, seed), estimator_labels(xy, groups, seed))


def test_kmeans_labels_checks_the_direct_path_once_then_takes_it(layouts, monkeypatch):
    monkeypatch.setattr(kmeans, "_DIRECT", [])
    calls = []
    monkeypatch.setattr(kmeans, "estimator_labels", lambda *a: calls.append(a) or estimator_labels(*a))
    xy = layouts[0]
    first = kmeans_labels(xy, 8, 7)
    assert kmeans._DIRECT == [True] and len(calls) == 1
    assert np.array_equal(kmeans_labels(xy, 8, 9), estimator_labels(xy, 8, 9))
    assert len(calls) == 1  # the second call went the direct way
    assert np.array_equal(first, estimator_labels(xy, 8, 7))


def test_kmeans_labels_fall_back_to_the_estimator_where_the_direct_path_breaks(layouts, monkeypatch):
    monkeypatch.setattr(kmeans, "_DIRECT", [])

    def broken(*args):
        raise AttributeError("module 'sklearn.cluster._kmeans' has no attribute '_kmeans_plusplus'")

    monkeypatch.setattr(kmeans, "direct_labels", broken)
    xy = layouts[2]
    assert np.array_equal(kmeans_labels(xy, 5, 3), estimator_labels(xy, 5, 3))
    assert kmeans._DIRECT == [False]
    assert np.array_equal(kmeans_labels(xy, 5, 4), estimator_labels(xy, 5, 4))
