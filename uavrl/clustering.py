"""Clustering of the discovered UEs (Algorithm 1): BIRCH, minimal enclosing circles, UAV areas.

BIRCH is scikit-learn's, with the UAV coverage d_thruav as its threshold and no fixed cluster
count (``n_clusters=None``): each leaf subcluster is a cluster, so the number of UAVs follows from
the data. scikit-learn's threshold bounds a subcluster's RMS radius, not its extent, so a
cluster's minimal enclosing circle can be wider than a UAV can reach; such clusters are reported
(:func:`oversized_clusters`) and, when asked, split (:func:`split_oversized_clusters`).
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray
from sklearn.cluster import Birch, KMeans

from uavrl.geometry import minimal_enclosing_circle


def relabel_in_order(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Labels renumbered 0..K-1 in order of first appearance (stable across equal inputs)."""
    _, first = np.unique(labels, return_index=True)
    order = labels[np.sort(first)]
    mapping = {int(old): new for new, old in enumerate(order)}
    return np.array([mapping[int(v)] for v in labels], dtype=np.int64)


def birch_clusters(
    points_xy_m: NDArray[np.float64], threshold_m: float, branching_factor: int = 50
) -> NDArray[np.int64]:
    """BIRCH labels (0..K-1) for the points, K chosen by the threshold (m) alone."""
    if len(points_xy_m) == 0:
        return np.empty(0, dtype=np.int64)
    if len(points_xy_m) == 1:
        return np.zeros(1, dtype=np.int64)
    model = Birch(threshold=threshold_m, branching_factor=branching_factor, n_clusters=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning for coincident points
        labels = model.fit_predict(points_xy_m)
    return relabel_in_order(labels.astype(np.int64))


def enclosing_circles(points_xy_m: NDArray[np.float64], labels: NDArray[np.int64]) -> NDArray[np.float64]:
    """(K, 3) minimal enclosing circle (centre x, centre y, radius; m) of every cluster."""
    k = int(labels.max()) + 1 if len(labels) else 0
    return np.array(
        [minimal_enclosing_circle(points_xy_m[labels == c]) for c in range(k)], dtype=float
    ).reshape(k, 3)


def oversized_clusters(circles: NDArray[np.float64], reach_m: float) -> NDArray[np.int64]:
    """Indices of the clusters whose enclosing radius exceeds ``reach_m`` (no position serves all)."""
    return np.flatnonzero(circles[:, 2] > reach_m)


def split_oversized_clusters(
    points_xy_m: NDArray[np.float64], labels: NDArray[np.int64], reach_m: float
) -> NDArray[np.int64]:
    """Bisect (k-means, k = 2, fixed seed) every cluster wider than ``reach_m`` until none is."""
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
        halves = KMeans(n_clusters=2, n_init=10, random_state=0).fit_predict(points_xy_m[members])
        labels[members[halves == 1]] = next_label
        queue += [c, next_label]
        next_label += 1
    return relabel_in_order(labels)
