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
chosen from ``RATIOS`` (∞ = the weighted mean) by the held-out error of each neighbour predicted
from the others, one ratio for the whole event (per-frame choices jitter). Near-copies (frames of
one source within ``DUPLICATE_SECONDS``) are held out together: held out alone, a neighbour is
predicted by its own clip's next frame and the smallest λ always looks best. Frames whose
neighbours' features do not vary (an ill-posed fit) keep the weighted mean.

An experiment, not part of the product: ``datadriven_variants.variant(pose_model="ridge")`` puts it
in place of the neighbours' weighted mean for ``scripts/limb_quality.py``; it was measured and not
made the default (docs/evaluation.md#limb-quality, docs/measurements.md "Experiment-only variants").
"""
from __future__ import annotations

import numpy as np

# Ridge parameter / mean Gram eigenvalue; np.inf is the weighted mean (no regression).
RATIOS = (0.03, 0.1, 0.3, 1.0, 3.0, np.inf)
DUPLICATE_SECONDS = 0.5  # neighbours of one source this close in time are held out together
SAMPLE_SECONDS = 0.1  # the ridge ratio is judged on frames this far apart
EPS = 1e-9


def _coefficients(gram: np.ndarray, cross: np.ndarray, weights: np.ndarray, ratio: float) -> np.ndarray:
    """Neighbour coefficients (n, k) of the weighted ridge prediction from raw inner products:
    ``gram`` (n, k, k) f_i·f_j, ``cross`` (n, k) f_i·f_q, ``weights`` (n, k) summing to 1 per row
    (zero weight: the neighbour is left out). Ratio inf: the weights themselves (the mean)."""
    if not np.isfinite(ratio):
        return weights.copy()
    kw = np.einsum("nij,nj->ni", gram, weights)
    wkw = np.einsum("ni,ni->n", weights, kw)
    centred = gram - kw[:, :, None] - kw[:, None, :] + wkw[:, None, None]  # (f_i − f̄)·(f_j − f̄)
    root = np.sqrt(np.maximum(weights, 0.0))
    g = root[:, :, None] * centred * root[:, None, :]
    b = root * (cross - kw - np.einsum("ni,ni->n", weights, cross)[:, None] + wkw[:, None])
    scale = np.einsum("nii->n", g) / weights.shape[1]  # mean eigenvalue: λ is relative to the spread
    posed = scale > EPS * max(float(scale.max(initial=0.0)), EPS)
    lam = np.where(posed, ratio * scale, 1.0)
    system = g + lam[:, None, None] * np.eye(g.shape[1])
    v = root * np.linalg.solve(system, b[..., None])[..., 0]  # W^½ (G + λI)⁻¹ b
    v[~posed] = 0.0
    return weights + v - weights * v.sum(axis=1, keepdims=True)


def ridge_coefficients(features: np.ndarray, query: np.ndarray, weights: np.ndarray, targets: np.ndarray,
                       ratios: tuple[float, ...] = RATIOS, together: np.ndarray | None = None,
                       sample: int = 1) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-frame neighbour coefficients of the local ridge prediction, and its held-out error.

    features: (L, k, D) neighbour feature vectors; query: (L, D) the query's; weights: (L, k)
    neighbour weights, each row summing to 1; targets: (L, k, q, 3) the neighbours' aligned
    positions (they choose the ratio); together: (L, k, k) bool, neighbour j is held out with
    neighbour i (near-duplicates: consecutive frames of one clip), default each alone; sample:
    every how many frames the ratio is judged on (the residuals returned cover every frame).

    The ratio is the one of ``ratios`` with the lowest weighted squared error of each neighbour
    predicted from the others (leave-one-group-out), summed over the frames. Returns the
    coefficients (L, k), rows summing to 1 (the prediction is ``combine(c, targets)``); the
    weighted mean squared held-out residual per frame and target marker (L, q) in the targets'
    units squared; and the chosen ratio (inf: the weighted mean).
    """
    # Relative to the query (the fit is translation invariant): better conditioned inner products.
    f = np.asarray(features, dtype=np.float64) - np.asarray(query, dtype=np.float64)[:, None]
    w = np.asarray(weights, dtype=np.float64)
    L, k = w.shape
    y = np.asarray(targets, dtype=np.float64).reshape(L, k, -1, 3)
    gram = np.einsum("tid,tjd->tij", f, f)
    cross = np.zeros((L, k))
    if together is None:
        together = np.broadcast_to(np.eye(k, dtype=bool), (L, k, k))
    kept = w[:, None, :] * ~together  # (L, i, j): weights without i's group
    total = kept.sum(axis=2, keepdims=True)
    usable = total[..., 0] > 1e-12
    kept = np.where(usable[..., None], kept / np.maximum(total, 1e-300), w[:, None, :])
    chosen = np.arange(0, L, max(1, int(sample)))
    best, best_error = np.inf, np.inf
    for ratio in ratios:
        residual = _held_out(gram[chosen], kept[chosen], usable[chosen], y[chosen], ratio)
        error = float(np.einsum("ti,tim->", w[chosen], residual))
        if error < best_error * (1 - 1e-9):
            best, best_error = ratio, error
    residual = _held_out(gram, kept, usable, y, best)
    coefficients = _coefficients(gram, cross, w, best)
    return coefficients, np.einsum("ti,tim->tm", w, residual), float(best)


def _held_out(gram, kept, usable, y, ratio) -> np.ndarray:
    """Squared residuals (L, k, q) of each neighbour predicted from the others (``kept`` weights)."""
    L, k = kept.shape[:2]
    c = _coefficients(np.repeat(gram, k, axis=0), gram.reshape(L * k, k), kept.reshape(L * k, k), ratio)
    c = c.reshape(L, k, k)
    return ((y - np.einsum("tij,tjmc->timc", c, y)) ** 2).sum(axis=3) * usable[..., None]


def combine(coefficients: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The per-frame combination Σ_j c_tj values_tj: (L, k, ...) -> (L, ...)."""
    return np.einsum("tk,tk...->t...", coefficients, values)


def near_duplicates(source: np.ndarray, frame: np.ndarray, span: int) -> np.ndarray:
    """(L, k, k) bool: neighbours i and j of a frame come from the same source within ``span`` frames
    (consecutive frames of one clip are near-copies; holding out one alone flatters a close fit)."""
    same = source[:, :, None] == source[:, None, :]
    return same & (np.abs(frame[:, :, None] - frame[:, None, :]) <= span)


def neighbour_features(query, neighbours) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """At the searched window frames (``neighbours.rows``, L of them): the query's normalised feature
    vectors (L, D) and its neighbours' (L, k, D), as the search compared them (``core.methods.datadriven``'s ``Query`` and ``Neighbours``), and each
    neighbour's source number and prior frame (L, k)."""
    from core.normalise import normalise

    rows = neighbours.rows  # the searched window frames
    L = len(rows)
    cols = [query.labels.index(f) for f in query.features]
    qfeat = normalise(query.window[rows][:, cols], query.centres[rows], query.rotations[rows]).reshape(L, -1)
    out = np.zeros((L, neighbours.k, qfeat.shape[1]))
    source = np.zeros((L, neighbours.k), dtype=int)
    frame = np.zeros((L, neighbours.k), dtype=np.int64)
    for number, pick in enumerate(neighbours.picks):
        if len(pick.rows):
            out[pick.rows, pick.slots] = pick.index.vectors(pick.frames)  # full features, also when projected
            source[pick.rows, pick.slots] = number
            frame[pick.rows, pick.slots] = pick.frames
    return qfeat, out, source, frame


def ridge_targets(query, neighbours, aligned) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``datadriven.mean_targets``'s contract from the ridge fit: pose, velocity and acceleration
    targets (L, q, 3) combining the ``aligned`` neighbour values (each (L, k, q, 3)) with the ridge
    coefficients, and the held-out squared error per frame and marker (L, q) as their variance."""
    p, v, a = aligned
    qfeat, nfeat, source, frame = neighbour_features(query, neighbours)
    together = near_duplicates(source, frame, int(round(DUPLICATE_SECONDS * query.rate)))
    spacing = float(np.median(np.diff(neighbours.rows))) if len(neighbours.rows) > 1 else 1.0
    sample = max(1, int(round(query.rate * SAMPLE_SECONDS / spacing)))  # in searched rows
    coefficients, variance, _ = ridge_coefficients(nfeat, qfeat, neighbours.weights, p, together=together,
                                                   sample=sample)
    return tuple(combine(coefficients, x) for x in (p, v, a)) + (variance,)
