"""Array helpers shared by the gap finder, the fill methods and the evaluation.

Runs of True samples, windows where a mask holds throughout, dilation of a mask in time, batched
rigid fits (Kabsch) and take-wide inter-marker distance statistics.
"""
from __future__ import annotations

import numpy as np

STATISTIC_FRAMES = 1000


def column_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of True along axis 0 of a (frames, columns) mask: (columns, starts, stops), ordered by
    column then start; each run covers rows [start, stop)."""
    mask = np.asarray(mask, dtype=bool)
    frames, columns = mask.shape
    padded = np.zeros((columns, frames + 2), dtype=np.int8)
    padded[:, 1:-1] = mask.T
    edges = np.diff(padded, axis=1)
    column, starts = np.nonzero(edges == 1)
    _, stops = np.nonzero(edges == -1)
    return column, starts, stops


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Runs of True of a 1-D mask: (starts, stops), each run [start, stop)."""
    _, starts, stops = column_runs(np.asarray(mask, dtype=bool)[:, None])
    return starts, stops


def window_starts(mask: np.ndarray, width: int) -> np.ndarray:
    """Starts b with ``mask[b:b + width]`` all True, ascending (none for width <= 0 or > len)."""
    mask = np.asarray(mask, dtype=bool)
    if width <= 0 or width > mask.size:
        return np.zeros(0, dtype=int)
    counts = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
    return np.flatnonzero(counts[width:] - counts[:-width] == width)


def dilate(mask: np.ndarray, margin: int) -> np.ndarray:
    """A 1-D mask grown by ``margin`` samples on each side of every True sample."""
    mask = np.asarray(mask, dtype=bool)
    if margin <= 0:
        return mask.copy()
    counts = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
    at = np.arange(mask.size)
    return counts[np.minimum(at + margin + 1, mask.size)] - counts[np.maximum(at - margin, 0)] > 0


def statistic_frames(n_frames: int, limit: int = STATISTIC_FRAMES) -> slice:
    """Evenly spaced frames (at most ``limit``) for take-wide statistics such as inter-marker distances;
    like the published PCA code's downsampling, it keeps long takes fast without changing the figures."""
    return slice(None, None, max(1, -(-n_frames // limit)))


def distance_statistics(positions: np.ndarray, marker: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and standard deviation (mm) of the distance from ``marker`` to every marker, over the
    frames where both are seen (``statistic_frames`` of them), and how many frames that was.

    Returns (mean, std, count), each (markers,); mean and std are 0 where count is 0.
    """
    positions = positions[statistic_frames(len(positions))]
    d = np.sqrt(np.square(positions - positions[:, marker:marker + 1]).sum(axis=2))
    seen = np.isfinite(d)
    count = seen.sum(axis=0)
    mean = np.where(seen, d, 0.0).sum(axis=0) / np.maximum(count, 1)
    var = (np.where(seen, d - mean, 0.0) ** 2).sum(axis=0) / np.maximum(count, 1)
    return mean, np.sqrt(var), count


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched least-squares rigid fits: rotations R (n, 3, 3) and translations t (n, 3) with
    ``R @ source_i + t ~ target_i``; source and target (n, points, 3), or (points, 3) for one fit.

    The rotation is the orthogonal polar factor of the cross-covariance, found by Newton iterations
    X <- (X + X^-T) / 2 (vectorised 3x3 algebra, much faster than batched SVDs). Fits where that
    does not give a rotation (a reflection, or a rank-deficient covariance: three points, planar or
    coincident ones) take the SVD solution with the smallest direction's sign corrected: a
    reflection is never returned.
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if source.ndim == 2:
        rotation, translation = kabsch(source[None], target[None])
        return rotation[0], translation[0]
    cs = source.mean(axis=1, keepdims=True)
    cd = target.mean(axis=1, keepdims=True)
    h = np.einsum("nmi,nmj->nij", target - cd, source - cs)  # R maximises tr(R^T h)
    x = h / np.maximum(np.linalg.norm(h, axis=(1, 2)), 1e-12)[:, None, None]
    if source.shape[1] <= 3:  # three points span a plane at most: straight to the SVD
        bad = np.ones(len(h), dtype=bool)
    else:
        bad = _polar(x)
    if bad.any():
        u, _, vt = np.linalg.svd(h[bad])
        d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
        u[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
        x[bad] = np.einsum("nij,njk->nik", u, vt)
    t = cd[:, 0] - np.einsum("nij,nj->ni", x, cs[:, 0])
    return x, t


def _polar(x: np.ndarray) -> np.ndarray:
    """Newton iterations towards the polar factor of ``x`` (n, 3, 3), in place; True where they did
    not give a rotation."""
    with np.errstate(all="ignore"):  # degenerate fits go to the SVD fallback
        for _ in range(30):
            new = 0.5 * (x + _inverse_transpose(x))
            done = np.nanmax(np.abs(new - x)) < 1e-10 if np.isfinite(new).any() else True
            x[...] = new
            if done:
                break
        bad = ~np.isfinite(x).all(axis=(1, 2))
        bad[~bad] = ~(np.linalg.det(x[~bad]) > 0)
        # A rank-deficient covariance (planar points) has no inverse: Newton does not converge.
        off = np.abs(np.einsum("nji,njk->nik", x, x) - np.eye(3)).max(axis=(1, 2))
        bad |= ~(off < 1e-6)
    return bad


def _inverse_transpose(m: np.ndarray) -> np.ndarray:
    """(n, 3, 3) inverse transposes by cofactors."""
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    cof = np.empty_like(m)
    cof[:, 0, 0] = m11 * m22 - m12 * m21
    cof[:, 0, 1] = m12 * m20 - m10 * m22
    cof[:, 0, 2] = m10 * m21 - m11 * m20
    cof[:, 1, 0] = m02 * m21 - m01 * m22
    cof[:, 1, 1] = m00 * m22 - m02 * m20
    cof[:, 1, 2] = m01 * m20 - m00 * m21
    cof[:, 2, 0] = m01 * m12 - m02 * m11
    cof[:, 2, 1] = m02 * m10 - m00 * m12
    cof[:, 2, 2] = m00 * m11 - m01 * m10
    det = m00 * cof[:, 0, 0] + m01 * cof[:, 0, 1] + m02 * cof[:, 0, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return cof / det[:, None, None]
