"""The k-means labels of the group mobility, as scikit-learn's ``KMeans`` gives them, for less.

:func:`uavrl.world.mobility.make_mobility` splits the walking targets into groups at every reset
of a ``group`` world by ``KMeans(n_clusters, n_init=1, random_state=seed).fit_predict(xy)`` on one
OpenMP thread. On the few hundred points of a layout, most of that call is its input checks and
thread-pool bookkeeping, which a batch of walking worlds pays at every copy's reset.
:func:`kmeans_labels` runs the same steps as ``KMeans.fit`` (scikit-learn 1.3 to 1.9: the data
centred on its mean, the squared norms, the tolerance scaled by the mean variance, k-means++
seeding from ``RandomState(seed)``, one Lloyd run on one thread) through scikit-learn's own
functions, so the labels are the same numbers (tests/test_kmeans.py holds them equal over many
seeds and layouts). Should those functions be missing or give other labels than the public
estimator on the first call of a process, every call goes through the estimator instead.
"""

from __future__ import annotations

from contextlib import AbstractContextManager

import numpy as np
from numpy.typing import NDArray
from sklearn.cluster import KMeans

TOL = 1e-4
"""``KMeans``' default relative tolerance."""
MAX_ITER = 300
"""``KMeans``' default iteration cap."""

_CONTROLLER: list = []
_DIRECT: list[bool] = []  # [True]: the direct path gave the estimator's labels on its first call


def one_thread() -> AbstractContextManager[object]:
    """A context in which OpenMP runs one thread (threadpoolctl's controller, made once: making one
    reads every loaded library's maps)."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="openmp")


def estimator_labels(xy_m: NDArray[np.float64], n_clusters: int, seed: int) -> NDArray[np.int64]:
    """``KMeans(n_clusters, n_init=1, random_state=seed).fit_predict(xy_m)`` (points in m) on one thread (the
    labels are thread-count independent; one thread is faster on a few hundred points)."""
    kmeans = KMeans(n_clusters=n_clusters, n_init=1, random_state=seed)
    with one_thread():
        return kmeans.fit_predict(xy_m).astype(np.int64)


def direct_labels(xy_m: NDArray[np.float64], n_clusters: int, seed: int) -> NDArray[np.int64]:
    """The steps of ``KMeans.fit`` (Lloyd, k-means++, one initialisation, unit weights, one thread)
    through scikit-learn's functions, without the estimator's checks."""
    from sklearn.cluster import _kmeans
    from sklearn.utils.extmath import row_norms

    x = np.array(xy_m, dtype=np.float64, order="C")  # fit's copy
    x -= x.mean(axis=0)  # fit centres the data for more accurate distances
    norms = row_norms(x, squared=True)
    weights = np.ones(x.shape[0], dtype=x.dtype)
    centres, _ = _kmeans._kmeans_plusplus(
        x,
        n_clusters,
        x_squared_norms=norms,
        sample_weight=weights,
        random_state=np.random.RandomState(seed),
    )
    labels = _kmeans._kmeans_single_lloyd(
        x, weights, centres, max_iter=MAX_ITER, tol=_kmeans._tolerance(x, TOL), n_threads=1
    )[0]
    return labels.astype(np.int64)


def kmeans_labels(xy_m: NDArray[np.float64], n_clusters: int, seed: int) -> NDArray[np.int64]:
    """(M,) the group of each point: :func:`estimator_labels`' numbers, by :func:`direct_labels`
    where that path gave them on this process's first call."""
    if not _DIRECT:
        reference = estimator_labels(xy_m, n_clusters, seed)
        try:
            same = bool(np.array_equal(direct_labels(xy_m, n_clusters, seed), reference))
        except (AttributeError, ImportError, TypeError):  # scikit-learn's functions moved
            same = False
        _DIRECT.append(same)
        return reference
    if _DIRECT[0]:
        return direct_labels(xy_m, n_clusters, seed)
    return estimator_labels(xy_m, n_clusters, seed)
