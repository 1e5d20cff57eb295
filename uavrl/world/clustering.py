"""Clustering of the discovered UEs (Algorithm 1): BIRCH, minimal enclosing circles, UAV areas.

BIRCH is scikit-learn's, with the UAV coverage d_thruav as its threshold and, by default, no fixed
cluster count (``n_clusters=None``): each leaf subcluster is a cluster, so the number of UAVs
follows from the data (the paper). With a count (``clustering.n_uavs``) BIRCH's own final step
merges the leaf subclusters into exactly that many clusters (scikit-learn's ``n_clusters``, an
agglomerative clustering of the subcluster centroids); when the threshold leaves fewer
subclusters than the count, the threshold is halved until it does not.

scikit-learn's threshold bounds a subcluster's RMS radius, not its extent, so a cluster's minimal
enclosing circle can be wider than a UAV can reach; such clusters are reported
(:func:`oversized_clusters`) and, when asked, split (:func:`split_oversized_clusters`; with a
count as well, the splitting comes after, so it can add UAVs beyond the count).

Both run scikit-learn's OpenMP code (BIRCH's nearest-subcluster search, k-means' Lloyd loop) on
one thread (:func:`single_threaded`). GNU OpenMP keeps its worker pool alive after a parallel
region and is not fork-safe: a process forked after a multi-threaded region inherits the pool's
state but not its threads, and its next parallel region waits forever at a barrier (gymnasium's
``AsyncVectorEnv`` with the default fork context hung that way in every child's constructor).
A one-thread region starts no pool, so none is alive across a fork, and a child that inherits
someone else's pool does not wait on it. The clusterings are of at most a few thousand points;
threads bought nothing.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray
from sklearn.cluster import Birch, KMeans
from threadpoolctl import threadpool_limits

from uavrl.core.geometry import minimal_enclosing_circle


@contextmanager
def single_threaded() -> Iterator[None]:
    """Run the enclosed scikit-learn calls with one OpenMP thread (no pool to survive a fork)."""
    with threadpool_limits(limits=1, user_api="openmp"):
        yield


def relabel_in_order(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Labels renumbered 0..K-1 in order of first appearance (stable across equal inputs)."""
    _, first = np.unique(labels, return_index=True)
    order = labels[np.sort(first)]
    mapping = {int(old): new for new, old in enumerate(order)}
    return np.array([mapping[int(v)] for v in labels], dtype=np.int64)


def birch_fit(
    points_xy_m: NDArray[np.float64],
    threshold_m: float,
    branching_factor: int = 50,
    n_clusters: int | None = None,
) -> tuple[NDArray[np.int64], float]:
    """BIRCH labels (0..K-1) and the threshold used (m).

    ``n_clusters=None``: K is set by the threshold alone. An integer: K = ``n_clusters`` (BIRCH's
    final global clustering), the threshold halved (at most 30 times) until the CF-tree has at
    least that many leaf subclusters.
    """
    if n_clusters is not None and not 1 <= n_clusters <= len(points_xy_m):
        raise ValueError(f"n_clusters = {n_clusters}; allowed: 1..{len(points_xy_m)} (the points)")
    if len(points_xy_m) == 0:
        return np.empty(0, dtype=np.int64), threshold_m
    if len(points_xy_m) == 1:
        return np.zeros(1, dtype=np.int64), threshold_m
    with warnings.catch_warnings(), single_threaded():
        warnings.simplefilter("ignore")  # ConvergenceWarning for coincident points
        if n_clusters is None:
            model = Birch(threshold=threshold_m, branching_factor=branching_factor, n_clusters=None)
            return relabel_in_order(model.fit_predict(points_xy_m).astype(np.int64)), threshold_m
        for _ in range(30):
            tree = Birch(threshold=threshold_m, branching_factor=branching_factor, n_clusters=None)
            tree.fit(points_xy_m)
            if len(tree.subcluster_centers_) >= n_clusters:
                break
            threshold_m /= 2.0
        model = Birch(threshold=threshold_m, branching_factor=branching_factor, n_clusters=n_clusters)
        labels = model.fit_predict(points_xy_m).astype(np.int64)
    return relabel_in_order(labels), threshold_m


def birch_clusters(
    points_xy_m: NDArray[np.float64],
    threshold_m: float,
    branching_factor: int = 50,
    n_clusters: int | None = None,
) -> NDArray[np.int64]:
    """BIRCH labels (0..K-1) for the points: K chosen by the threshold (m), or ``n_clusters``."""
    return birch_fit(points_xy_m, threshold_m, branching_factor, n_clusters)[0]


def enclosing_circles(points_xy_m: NDArray[np.float64], labels: NDArray[np.int64]) -> NDArray[np.float64]:
    """(K, 3) minimal enclosing circle (centre x, centre y, radius; m) of every cluster."""
    k = int(labels.max()) + 1 if len(labels) else 0
    return np.array(
        [minimal_enclosing_circle(points_xy_m[labels == c]) for c in range(k)], dtype=float
    ).reshape(k, 3)


def oversized_clusters(circles: NDArray[np.float64], reach_m: float) -> NDArray[np.int64]:
    """Indices of the clusters whose enclosing radius (``circles[:, 2]``, m) exceeds ``reach_m`` (m):
    no position serves all."""
    return np.flatnonzero(circles[:, 2] > reach_m)


def split_oversized_clusters(
    points_xy_m: NDArray[np.float64], labels: NDArray[np.int64], reach_m: float
) -> NDArray[np.int64]:
    """Bisect (k-means, k = 2, fixed seed) every cluster of the points (m) wider than ``reach_m`` (m)
    until none is."""
    labels = labels.copy()
    queue = list(range(int(labels.max()) + 1 if len(labels) else 0))
    next_label = len(queue)
    while queue:
        c = queue.pop(0)
        members = np.flatnonzero(labels == c)
        if len(members) < 2:
            continue
        if minimal_enclosing_circle(points_xy_m[members])[2] <= reach_m:
            continue
        with single_threaded():
            halves = KMeans(n_clusters=2, n_init=10, random_state=0).fit_predict(points_xy_m[members])
        labels[members[halves == 1]] = next_label
        queue += [c, next_label]
        next_label += 1
    return relabel_in_order(labels)
