"""Array helpers shared by the gap finder, the fill methods and the evaluation.

Runs of True samples, windows where a mask holds throughout, dilation of a mask in time, batched
rigid fits (Kabsch) and take-wide inter-marker distance statistics.
"""
from __future__ import annotations

import numpy as np

from .take_cache import DISTANCE_STATISTICS

STATISTIC_FRAMES = 1000
# Three points whose angle's sine is below this are a line to ``kabsch`` (the SVD decides): closer to
# a line the normal-completed fit is ill-conditioned and leaves the SVD's answer by more than 1e-8 mm.
NORMAL_SINE = 1e-2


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
    mean, std, count = distance_statistics_of(positions, [marker])
    return mean[0], std[0], count[0]


def distance_statistics_of(positions: np.ndarray, markers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``distance_statistics`` of several markers at once: (mean, std, count), each (len(markers),
    markers). The same sums in the same order (x² + y² + z², then frame after frame), on contiguous
    coordinate rows."""
    coords = np.ascontiguousarray(positions[statistic_frames(len(positions))].transpose(2, 0, 1))
    markers = np.asarray(markers, dtype=int)
    total = None
    for axis in coords:  # (frames, markers) each
        diff = axis[None, :, :] - axis[:, markers].T[:, :, None]  # (len(markers), frames, markers)
        total = diff * diff if total is None else total + diff * diff
    d = np.sqrt(total)
    seen = np.isfinite(d)
    count = seen.sum(axis=1)
    mean = np.where(seen, d, 0.0).sum(axis=1) / np.maximum(count, 1)
    var = (np.where(seen, d - mean[:, None], 0.0) ** 2).sum(axis=1) / np.maximum(count, 1)
    return mean, np.sqrt(var), count


def take_distance_statistics(take, marker: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``distance_statistics(take.positions, marker)``, computed once per take and marker (read-only
    arrays, in the take's cache). A trial take (``TakeCache.derive``) answers with its source's
    statistics: take-wide figures that a hidden trial window hardly changes, computed once per event
    instead of once per trial and candidate."""
    take = statistics_owner(take)
    return take.cache.get(DISTANCE_STATISTICS, int(marker),
                          lambda: _read_only(distance_statistics(take.positions, marker)))


# Markers per batch of ``cache_distance_statistics``: (batch, frames, markers) arrays stay a few MB.
STATISTIC_BATCH = 8


def cache_distance_statistics(take, markers) -> None:
    """Compute ``take_distance_statistics`` of all ``markers`` not cached yet in one batch
    (``distance_statistics_of``): the fill methods ask for every marker of an event."""
    take = statistics_owner(take)
    cache = take.cache
    wanted = cache.missing_keys(DISTANCE_STATISTICS, (int(m) for m in markers))
    for first in range(0, len(wanted), STATISTIC_BATCH):
        batch = wanted[first:first + STATISTIC_BATCH]
        mean, std, count = distance_statistics_of(take.positions, batch)
        for i, marker in enumerate(batch):
            cache.put(DISTANCE_STATISTICS, marker, _read_only((mean[i], std[i], count[i])))


def statistics_owner(take):
    """The take whose distance statistics ``take`` uses: its trial source, if any, recursively."""
    while take.cache.origin is not None:
        take = take.cache.origin.take
    return take


def _read_only(stats: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    stats = tuple(np.array(array) for array in stats)  # own copies, not views of a batch
    for array in stats:
        array.flags.writeable = False
    return stats


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched least-squares rigid fits: rotations R (n, 3, 3) and translations t (n, 3) with
    ``R @ source_i + t ~ target_i``; source and target (n, points, 3), or (points, 3) for one fit.

    The rotation is the orthogonal polar factor of the cross-covariance, found by scaled Newton
    iterations (``_polar``; vectorised 3x3 algebra, much faster than batched SVDs); for three points,
    the polar factor of the cross-covariance completed by the triangles' normals
    (``_normals_product``). Fits where that does not give a rotation (a reflection, or a
    rank-deficient covariance: two points, collinear,
    planar or coincident ones) take the SVD solution with the smallest direction's sign corrected:
    a reflection is never returned.
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if source.ndim == 2:
        rotation, translation = kabsch(source[None], target[None])
        return rotation[0], translation[0]
    cs = source.mean(axis=1, keepdims=True)
    cd = target.mean(axis=1, keepdims=True)
    a, b = target - cd, source - cs
    h = a[:, 0, :, None] * b[:, 0, None, :]  # sum over points of the outer products: R maximises tr(R^T h)
    for point in range(1, a.shape[1]):
        h += a[:, point, :, None] * b[:, point, None, :]
    x = h / np.maximum(np.linalg.norm(h, axis=(1, 2)), 1e-12)[:, None, None]
    flat = np.zeros(len(h), dtype=bool)
    if source.shape[1] == 3:  # a plane at most: its normals make the covariance invertible
        product, flat = _normals_product(a, b)
        x += product
        x /= np.maximum(np.linalg.norm(x, axis=(1, 2)), 1e-12)[:, None, None]
    if source.shape[1] < 3:  # a line at most: straight to the SVD
        bad = np.ones(len(h), dtype=bool)
    else:
        bad = _polar(x) | flat
    if bad.any():
        u, _, vt = np.linalg.svd(h[bad])
        d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
        u[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
        x[bad] = np.einsum("nij,njk->nik", u, vt)
    t = cd[:, 0] - np.einsum("nij,nj->ni", x, cs[:, 0])
    return x, t


def _normals_product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """n_a n_b^T for the unit normals of triangles ``a`` and ``b`` (n, 3, 3), oriented by point order,
    and where the points of either are within ``NORMAL_SINE`` of a line (product 0: not unique, the
    SVD decides).

    The cross-covariance h of three points has rank 2 at most: h = U diag(s1, s2, 0) V^T with the
    normals as U's and V's third columns (up to sign). h / |h| + n_a n_b^T has the same U and V and
    third singular value +-1, so its polar factor is U diag(1, 1, +-1) V^T: the best rotation when
    its determinant is positive (the sign the SVD solution forces), else a reflection, which
    ``_polar`` rejects to the SVD.
    """
    units, flat = [], np.zeros(len(a), dtype=bool)
    for points in (a, b):
        first, second = points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]
        normal = np.cross(first, second)
        size = np.linalg.norm(normal, axis=1)
        line = ~(size > NORMAL_SINE * np.linalg.norm(first, axis=1) * np.linalg.norm(second, axis=1))
        units.append(np.where(line[:, None], 0.0, normal / np.where(line, 1.0, size)[:, None]))
        flat |= line
    return units[0][:, :, None] * units[1][:, None, :], flat


def _polar(x: np.ndarray) -> np.ndarray:
    """Newton iterations towards the polar factor of ``x`` (n, 3, 3), in place; True where they did
    not give a rotation.

    Scaled Newton (Higham): X <- (g X + (g X)^-T) / 2 with g = sqrt(|X^-1| / |X|) (Frobenius),
    iterating only the fits not converged yet, on the nine entries as contiguous rows.
    """
    n = len(x)
    entries = np.ascontiguousarray(x.reshape(n, 9).T)  # (9, n): row 3 i + j is X[:, i, j]
    with np.errstate(all="ignore"):  # degenerate fits go to the SVD fallback
        active = np.arange(n)
        current = entries
        for _ in range(30):
            inverse_t, _ = _cofactor_inverse_transpose(current)
            scale = np.sqrt(np.sqrt((inverse_t ** 2).sum(axis=0) / (current ** 2).sum(axis=0)))
            new = 0.5 * (scale * current + inverse_t / scale)
            change = np.abs(new - current).max(axis=0)
            going = change >= 1e-10  # NaN (no inverse) stops too: the checks below catch it
            if going.all():
                current = new
                if active.size == n:
                    entries = new
                else:
                    entries[:, active] = new
                continue
            entries[:, active] = new
            if not going.any():
                break
            active = active[going]
            current = new[:, going]
        _, det = _cofactor_inverse_transpose(entries)
        # X^T X - I: a rank-deficient covariance (planar points) has no inverse, Newton does not converge.
        rows = entries.reshape(3, 3, n)
        off = np.zeros(n)
        for i in range(3):
            for k in range(i, 3):
                product = rows[0, i] * rows[0, k] + rows[1, i] * rows[1, k] + rows[2, i] * rows[2, k]
                off = np.fmax(off, np.abs(product - (1.0 if i == k else 0.0)))
        bad = ~np.isfinite(entries).all(axis=0) | ~(det > 0) | ~(off < 1e-6)
    x[...] = entries.T.reshape(n, 3, 3)
    return bad


def _cofactor_inverse_transpose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse transposes by cofactors, and determinants, of 3x3 matrices given as (9, n) rows."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    cof = np.empty_like(m)
    cof[0] = m11 * m22 - m12 * m21
    cof[1] = m12 * m20 - m10 * m22
    cof[2] = m10 * m21 - m11 * m20
    cof[3] = m02 * m21 - m01 * m22
    cof[4] = m00 * m22 - m02 * m20
    cof[5] = m01 * m20 - m00 * m21
    cof[6] = m01 * m12 - m02 * m11
    cof[7] = m02 * m10 - m00 * m12
    cof[8] = m00 * m11 - m01 * m10
    det = m00 * cof[0] + m01 * cof[1] + m02 * cof[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return cof / det, det
