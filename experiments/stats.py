"""Statistics across seeds, the rliable way (Agarwal et al., NeurIPS 2021), with scipy.

- IQM: the interquartile mean, ``scipy.stats.trim_mean(x, 0.25)`` (rliable's ``aggregate_iqm``).
- 95% confidence intervals by the stratified percentile bootstrap: ``scipy.stats.bootstrap`` with
  one sample per task, each resampled on its own (that is what "stratified" means).
- Probability of improvement P(X > Y): the Mann-Whitney U statistic over the runs of two agents,
  averaged over tasks, with a stratified bootstrap CI over both agents' runs.

The ``rliable`` package is not used: its dependency chain (``arch``) does not import with pandas 3
at the time of writing; scipy gives the same estimators.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

N_RESAMPLES = 2000


def iqm(x: ArrayLike) -> float:
    """Interquartile mean (mean of the middle 50%)."""
    x = np.asarray(x, dtype=float).ravel()
    return float(stats.trim_mean(x, 0.25)) if len(x) else float("nan")


def _iqm_of_concat(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def percentile_ci(
    samples: tuple[np.ndarray, ...], statistic, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """(low, high) of scipy's percentile bootstrap, each sample resampled on its own (stratified)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns on degenerate resamples of tiny samples
        res = stats.bootstrap(
            samples,
            statistic,
            n_resamples=N_RESAMPLES,
            confidence_level=confidence,
            method="percentile",
            vectorized=True,
            random_state=np.random.default_rng(seed),
        )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def iqm_ci(tasks: Sequence[ArrayLike], confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """(IQM, low, high) over the runs of several tasks, stratified bootstrap per task.

    ``tasks`` is a list of per-task arrays of run scores (one array for a single task). With fewer
    than two runs in every task the interval is NaN; with identical scores it collapses to them.
    """
    samples = [np.asarray(t, dtype=float).ravel() for t in tasks]
    samples = [s[np.isfinite(s)] for s in samples]
    samples = [s for s in samples if len(s)]
    if not samples:
        return float("nan"), float("nan"), float("nan")
    point = iqm(np.concatenate(samples))
    if all(len(s) < 2 for s in samples):
        return point, float("nan"), float("nan")
    if np.ptp(np.concatenate(samples)) == 0:
        return point, point, point
    return (point, *percentile_ci(tuple(samples), _iqm_of_concat, confidence, seed))


def probability_of_improvement(x: ArrayLike, y: ArrayLike) -> float:
    """P(X > Y) for one task: the Mann-Whitney U of x over y, / (n m) (ties count 1/2)."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if not len(x) or not len(y):
        return float("nan")
    return float(stats.mannwhitneyu(x, y, alternative="two-sided").statistic / (len(x) * len(y)))


def _poi_statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean over tasks of P(X > Y); samples are (x_1, y_1, x_2, y_2, ...), runs on ``axis``."""
    vals = []
    for a, b in zip(samples[::2], samples[1::2]):
        a = np.moveaxis(a, axis, -1)[..., :, None]
        b = np.moveaxis(b, axis, -1)[..., None, :]
        vals.append((a > b).mean(axis=(-1, -2)) + 0.5 * (a == b).mean(axis=(-1, -2)))
    return np.mean(vals, axis=0)


def poi_ci(
    x_tasks: Sequence[ArrayLike], y_tasks: Sequence[ArrayLike], confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(P(X > Y) averaged over tasks, low, high), bootstrapping every task's x and y runs."""
    xs = [np.asarray(t, dtype=float).ravel() for t in x_tasks]
    ys = [np.asarray(t, dtype=float).ravel() for t in y_tasks]
    point = float(np.mean([probability_of_improvement(a, b) for a, b in zip(xs, ys)]))
    if all(len(a) < 2 or len(b) < 2 for a, b in zip(xs, ys)):
        return point, float("nan"), float("nan")
    samples = tuple(v for pair in zip(xs, ys) for v in pair)
    if np.ptp(np.concatenate(samples)) == 0:
        return point, point, point
    return (point, *percentile_ci(samples, _poi_statistic, confidence, seed))


def paired_difference(x: ArrayLike, y: ArrayLike, confidence: float = 0.95, seed: int = 0) -> dict:
    """Mean of x - y over paired runs (the same seed) with a bootstrap CI, and how often x > y.

    Use it when the runs of two agents share their seeds (here: the same UAV deployment and the
    same evaluation episodes), so that the seed-to-seed spread cancels out.
    """
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    d = d[np.isfinite(d)]
    out = {
        "mean": float(d.mean()) if len(d) else float("nan"),
        "low": float("nan"),
        "high": float("nan"),
        "wins": int((d > 0).sum()),
        "n": int(len(d)),
    }
    if len(d) >= 2 and np.ptp(d) > 0:
        out["low"], out["high"] = percentile_ci((d,), np.mean, confidence, seed)
    elif len(d) >= 2:
        out["low"] = out["high"] = out["mean"]
    return out


def curve_band(
    curves: ArrayLike, confidence: float = 0.95, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pointwise IQM over seeds (rows) of a (seeds, points) array and its bootstrap CI band."""
    curves = np.asarray(curves, dtype=float)
    point = stats.trim_mean(curves, 0.25, axis=0)
    if curves.shape[0] < 2:
        return point, point.copy(), point.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap(
            (curves,),
            lambda x, axis: stats.trim_mean(x, 0.25, axis=axis),
            axis=0,
            n_resamples=500,
            confidence_level=confidence,
            method="percentile",
            vectorized=True,
            random_state=np.random.default_rng(seed),
        )
    low = np.where(np.isfinite(res.confidence_interval.low), res.confidence_interval.low, point)
    high = np.where(np.isfinite(res.confidence_interval.high), res.confidence_interval.high, point)
    return point, low, high


def moving_average(x: ArrayLike, window: int) -> np.ndarray:
    """Trailing moving average (the first window-1 points average what is there)."""
    x = np.asarray(x, dtype=float)
    if window <= 1 or len(x) == 0:
        return x.copy()
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty(len(x))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(0, k - window)
    out[:] = (c[k] - c[lo]) / (k - lo)
    return out


def convergence_episode(curve: ArrayLike, fraction: float = 0.95, window: int | None = None) -> float:
    """Episodes to convergence of a training curve (higher is better).

    The curve is smoothed by a trailing moving average of ``window`` episodes (default 2% of the
    run, at least 10). Its start is the first full window's value, its plateau the mean of the
    last 10% of episodes. Convergence is the first episode whose smoothed value reaches
    start + ``fraction`` (plateau - start). NaN when the plateau is not above the start by more
    than 1% of the curve's range and three standard errors of a window mean (nothing learned).
    """
    x = np.asarray(curve, dtype=float)
    n = len(x)
    if n < 2:
        return float("nan")
    w = window or max(10, n // 50)
    w = min(w, n)
    ma = moving_average(x, w)
    start = ma[w - 1]
    tail = x[-max(1, n // 10) :]
    plateau = float(np.mean(tail))
    spread = float(np.ptp(x)) or 1.0
    noise = 3.0 * float(np.std(tail)) / np.sqrt(w)  # three standard errors of a window's mean
    if plateau - start <= max(0.01 * spread, noise):
        return float("nan")
    hit = np.flatnonzero(ma[w - 1 :] >= start + fraction * (plateau - start))
    return float(hit[0] + w) if len(hit) else float("nan")


def paired_difference_two_level(
    x: ArrayLike, y: ArrayLike, groups: ArrayLike, confidence: float = 0.95, seed: int = 0
) -> dict:
    """Mean of x - y over paired runs with a two-level (hierarchical) bootstrap CI.

    ``groups`` labels each pair with its layout. Each of the ``N_RESAMPLES`` resamples draws the
    layouts with replacement, then, within each drawn layout, that layout's pairs (its seeds) with
    replacement (stratified by layout and seed); its statistic is the mean over the drawn layouts of
    their resampled means. The CI is the percentile interval of those statistics. Use it where a
    pair's value is not independent of its layout's other pairs (a baseline with one value per
    layout, as ``planner_static``): :func:`paired_difference` resamples the pairs as if independent,
    and its CI is too narrow when the layouts differ.

    ``mean`` is the mean over layouts of each layout's mean difference (the pair mean where every
    layout has the same number of pairs); ``wins`` and ``n`` count pairs, ``layouts`` the layouts.
    The layouts are drawn first, from the generator ``numpy.random.default_rng(seed)``, as an
    ``(N_RESAMPLES, layouts)`` integer array (scipy's bootstrap draws the same), so with every
    layout's pairs equal the CI is the one-level bootstrap of the layout means. With fewer than two
    layouts the CI is NaN; with every difference equal it is that value. Units: those of x and y.
    """
    d = np.asarray(x, dtype=float).ravel() - np.asarray(y, dtype=float).ravel()
    g = np.asarray(groups).ravel()
    if len(g) != len(d):
        raise ValueError(f"groups: {len(g)} labels for {len(d)} pairs (one label per pair)")
    keep = np.isfinite(d)
    d, g = d[keep], g[keep]
    labels = list(dict.fromkeys(g.tolist()))  # in first-seen order
    per = [d[g == k] for k in labels]
    out = {
        "mean": float(np.mean([p.mean() for p in per])) if per else float("nan"),
        "low": float("nan"),
        "high": float("nan"),
        "wins": int((d > 0).sum()),
        "n": int(len(d)),
        "layouts": len(per),
    }
    if len(per) < 2:
        return out
    if np.ptp(d) == 0:
        out["low"] = out["high"] = out["mean"]
        return out
    sizes = np.array([len(p) for p in per])
    table = np.zeros((len(per), sizes.max()))
    for i, p in enumerate(per):
        table[i, : len(p)] = p
    rng = np.random.default_rng(seed)
    drawn = rng.integers(0, len(per), (N_RESAMPLES, len(per)))  # layouts, with replacement
    n = sizes[drawn]  # (resamples, layouts): each drawn layout's number of pairs
    picks = rng.integers(0, n[..., None], (*drawn.shape, sizes.max()))  # its seeds, with replacement
    used = np.arange(sizes.max()) < n[..., None]  # a layout with fewer pairs draws only as many
    means = (table[drawn[..., None], picks] * used).sum(axis=-1) / n
    theta = means.mean(axis=-1)
    alpha = (1 - confidence) / 2
    out["low"], out["high"] = (float(v) for v in np.percentile(theta, [100 * alpha, 100 * (1 - alpha)]))
    return out


def iqm_ci_two_level(
    tasks: Sequence[ArrayLike], groups: Sequence[ArrayLike], confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(IQM, low, high) over the runs of several tasks, with a two-level bootstrap stratified by task.

    ``tasks``: per task, its runs' scores; ``groups``: per task, each run's layout. Each of the
    ``N_RESAMPLES`` resamples draws, within every task on its own, the task's layouts with
    replacement, then each drawn layout's runs (its seeds) with replacement, and takes the IQM of
    all the tasks' drawn runs together; the CI is the percentile interval of those IQMs. Use it
    where runs of one layout are not independent (a baseline with one value per layout; seeds that
    share a layout's UEs): :func:`iqm_ci` resamples the runs as if independent, and its CI is too
    narrow when the layouts differ. The point is :func:`iqm` of every run, as :func:`iqm_ci`'s.

    The draws come from ``numpy.random.default_rng(seed)``, task by task: that task's layouts as an
    ``(N_RESAMPLES, layouts)`` integer array (as scipy's bootstrap draws them), then its runs
    within them. Non-finite scores are dropped first. With fewer than two runs in every task the
    interval is NaN; with identical scores it is that value. Units: those of the scores."""
    samples, labels = [], []
    for x, g in zip(tasks, groups, strict=True):
        x = np.asarray(x, dtype=float).ravel()
        g = np.asarray(g).ravel()
        if len(g) != len(x):
            raise ValueError(f"groups: {len(g)} labels for {len(x)} runs (one label per run)")
        keep = np.isfinite(x)
        if keep.any():
            samples.append(x[keep])
            labels.append(g[keep])
    if not samples:
        return float("nan"), float("nan"), float("nan")
    every = np.concatenate(samples)
    point = iqm(every)
    if all(len(s) < 2 for s in samples):
        return point, float("nan"), float("nan")
    if np.ptp(every) == 0:
        return point, point, point
    rng = np.random.default_rng(seed)
    drawn_runs = []
    for x, g in zip(samples, labels):
        keys = list(dict.fromkeys(g.tolist()))  # in first-seen order
        per = [x[g == k] for k in keys]
        sizes = np.array([len(p) for p in per])
        table = np.zeros((len(per), sizes.max()))
        for i, p in enumerate(per):
            table[i, : len(p)] = p
        drawn = rng.integers(0, len(per), (N_RESAMPLES, len(per)))  # layouts, with replacement
        n = sizes[drawn]
        picks = rng.integers(0, n[..., None], (*drawn.shape, sizes.max()))  # its runs, with replacement
        values = table[drawn[..., None], picks]
        if (sizes == sizes[0]).all():  # every layout with as many runs: one array of resamples
            drawn_runs.append(values.reshape(N_RESAMPLES, -1))
        else:  # a layout with fewer runs draws only as many: a ragged resample, NaN-padded
            used = np.arange(sizes.max()) < n[..., None]
            drawn_runs.append(np.where(used, values, np.nan).reshape(N_RESAMPLES, -1))
    runs = np.concatenate(drawn_runs, axis=1)
    if np.isnan(runs).any():
        theta = np.array([stats.trim_mean(r[np.isfinite(r)], 0.25) for r in runs])
    else:
        theta = stats.trim_mean(runs, 0.25, axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.percentile(theta, [100 * alpha, 100 * (1 - alpha)])
    return point, float(low), float(high)
