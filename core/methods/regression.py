"""Local linear (ridge) regression of the missing markers on the visible features (Chai & Hodgins 2005).

For each window frame t of a data-driven fill, its k nearest prior poses carry feature vectors f_j
(the normalised visible markers the search used), weights w_j (summing to 1) and aligned targets
y_j (the event markers' positions in the query's frame). Instead of the weighted mean of the y_j,
a weighted ridge regression y ≈ ȳ + B (f − f̄) over the neighbours (features centred on their
weighted mean f̄, the intercept unpenalised) is evaluated at the query's features f_q.

With k neighbours and D ≫ k feature dimensions the fit is solved in its dual (k × k) form, for all
frames at once. The prediction is a reweighting of the neighbours: coefficients c_j summing to 1
(possibly negative), so the same c also combine the neighbours' velocities and accelerations.
The ridge parameter λ = ratio × mean eigenvalue of the weighted feature Gram matrix, with the ratio
chosen from ``RATIOS`` (∞ = the weighted mean) by the closed-form leave-one-out error over the
neighbours of every frame, one ratio for the whole event (per-frame choices jitter). Frames whose
neighbours' features do not vary (an ill-posed fit) keep the weighted mean.
"""
from __future__ import annotations

import numpy as np

# Ridge parameter / mean Gram eigenvalue; np.inf is the weighted mean (no regression).
RATIOS = (0.03, 0.1, 0.3, 1.0, 3.0, np.inf)
EPS = 1e-9


def _centred(features: np.ndarray, query: np.ndarray, weights: np.ndarray):
    """sqrt-weighted centred features A (L, k, D) and the query's offset b = A (f_q − f̄) (L, k)."""
    f = np.asarray(features, dtype=np.float64)
    mean = np.einsum("tk,tkd->td", weights, f)
    root = np.sqrt(np.maximum(weights, 0.0))
    a = root[..., None] * (f - mean[:, None])
    b = np.einsum("tkd,td->tk", a, np.asarray(query, dtype=np.float64) - mean)
    return a, b, root


def ridge_coefficients(features: np.ndarray, query: np.ndarray, weights: np.ndarray, targets: np.ndarray,
                       ratios: tuple[float, ...] = RATIOS) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-frame neighbour coefficients of the local ridge prediction, and its leave-one-out error.

    features: (L, k, D) neighbour feature vectors; query: (L, D) the query's; weights: (L, k)
    neighbour weights, each row summing to 1; targets: (L, k, q, 3) the neighbours' aligned
    positions (used to choose the ratio). Returns coefficients (L, k), rows summing to 1 (the
    prediction is ``einsum("tk,tk...->t...", c, targets)``); the weighted mean squared
    leave-one-out residual per frame and target marker (L, q) in the targets' units squared; and
    the chosen ratio (inf: the weighted mean).
    """
    w = np.asarray(weights, dtype=np.float64)
    L, k = w.shape
    y = np.asarray(targets, dtype=np.float64).reshape(L, k, -1, 3)
    a, b, root = _centred(features, query, w)
    gram = np.einsum("tkd,tjd->tkj", a, a)
    s, u = np.linalg.eigh(gram)  # (L, k), (L, k, k)
    s = np.maximum(s, 0.0)
    scale = s.sum(axis=1) / k  # mean eigenvalue: λ is relative to the features' spread
    posed = scale > EPS * max(float(scale.max(initial=0.0)), EPS)
    yc = y - np.einsum("tk,tkmc->tmc", w, y)[:, None]
    wy = root[:, :, None, None] * yc
    uty = np.einsum("tkj,tkmc->tjmc", u, wy)
    utb = np.einsum("tkj,tk->tj", u, b)
    best, best_error, best_loo = np.inf, np.inf, None
    for ratio in ratios:
        loo = _loo(s, u, uty, yc, w, root, scale, ratio, posed)
        error = float(np.einsum("tk,tkm->", w, loo))
        if best_loo is None or error < best_error * (1 - 1e-9):
            best, best_error, best_loo = ratio, error, loo
    coefficients = w.copy()
    if np.isfinite(best):
        lam = np.where(posed, best * scale, np.inf)[:, None]
        shrink = np.where(posed[:, None], 1.0 / (s + lam), 0.0)
        v = root * np.einsum("tkj,tj->tk", u, shrink * utb)  # W^½ (G + λI)⁻¹ b
        coefficients = w + v - w * v.sum(axis=1, keepdims=True)
    variance = np.einsum("tk,tkm->tm", w, best_loo)
    return coefficients, variance, float(best)


def _loo(s, u, uty, yc, w, root, scale, ratio, posed) -> np.ndarray:
    """Squared leave-one-out residuals (L, k, q) of the ridge fit with λ = ratio × scale; the
    intercept's leverage w_i is included, so ratio ∞ scores the weighted mean."""
    if np.isfinite(ratio):
        factor = np.where(posed[:, None], s / (s + ratio * scale[:, None] + EPS), 0.0)  # (L, k)
    else:
        factor = np.zeros_like(s)
    fitted = np.einsum("tkj,tj,tjmc->tkmc", u, factor, uty)  # H W^½ yc
    safe = np.where(root > 0, root, 1.0)[:, :, None, None]
    residual = yc - np.where(root[:, :, None, None] > 0, fitted / safe, 0.0)
    leverage = w + np.einsum("tkj,tj->tk", u ** 2, factor)
    residual = residual / np.maximum(1.0 - leverage, 1e-6)[:, :, None, None]
    return (residual ** 2).sum(axis=3)


def combine(coefficients: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The per-frame combination Σ_j c_tj values_tj: (L, k, ...) -> (L, ...)."""
    return np.einsum("tk,tk...->t...", coefficients, values)


def neighbour_features(query, neighbours) -> tuple[np.ndarray, np.ndarray]:
    """The query's normalised feature vectors (L, D) and its neighbours' (L, k, D), as the search
    compared them (``core.methods.datadriven``'s ``Query`` and ``Neighbours``)."""
    from ..normalise import normalise

    L = len(query.window)
    cols = [query.labels.index(f) for f in query.features]
    qfeat = normalise(query.window[:, cols], query.centres, query.rotations).reshape(L, -1)
    out = np.zeros((L, neighbours.k, qfeat.shape[1]))
    for pick in neighbours.picks:
        if len(pick.rows):
            data = pick.index.data if pick.index.data is not None else pick.index.tree.data
            out[pick.rows, pick.slots] = data[pick.frames]
    return qfeat, out
