"""Small helpers shared by the fill methods: the event's output array and its gaps, and a batched Kabsch."""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..gaps import Gap, GapEvent


def empty_answer(event: GapEvent) -> np.ndarray:
    """NaN positions for the event window and markers: (event frames, event markers, 3)."""
    return np.full((event.stop - event.start, len(event.markers), 3), np.nan)


def event_gaps(event: GapEvent) -> Iterator[tuple[int, Gap]]:
    """(column in the event's answer, gap) for every gap of the event."""
    columns = {marker: column for column, marker in enumerate(event.markers)}
    for gap in event.gaps:
        yield columns[gap.marker], gap


def rows(event: GapEvent, gap: Gap) -> slice:
    """The gap's rows in the event's answer."""
    return slice(gap.start - event.start, gap.stop - event.start)


STATISTIC_FRAMES = 1000


def statistic_frames(n_frames: int, limit: int = STATISTIC_FRAMES) -> slice:
    """Evenly spaced frames (at most ``limit``) for take-wide statistics such as inter-marker distances;
    like the published PCA code's downsampling, it keeps long takes fast without changing the figures."""
    return slice(None, None, max(1, -(-n_frames // limit)))


EDGE_REASON = "edge gap: {method} needs observed data on both sides"


def observed_before(visible: np.ndarray, start: int, count: int, span: int) -> np.ndarray:
    """Indices of up to ``count`` visible samples before ``start``, no further back than ``span`` samples."""
    lo = max(0, start - span)
    idx = np.flatnonzero(visible[lo:start]) + lo
    return idx[-count:]


def observed_after(visible: np.ndarray, stop: int, count: int, span: int) -> np.ndarray:
    """Indices of up to ``count`` visible samples from ``stop`` on, no further than ``span`` samples."""
    idx = np.flatnonzero(visible[stop:stop + span]) + stop
    return idx[:count]


def kabsch(source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms mapping ``source`` onto ``target``, batched.

    source, target: (..., points, 3). Returns rotations (..., 3, 3) and translations (..., 3) with
    ``target ~ source @ R.T + t``. Proper rotations only: a reflection is never returned, even for
    (near-)planar or noisy point sets (the sign of the smallest singular direction is corrected).
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if weights is None:
        weights = np.ones(source.shape[-2])
    w = (np.asarray(weights, dtype=np.float64) / np.sum(weights))[:, None]
    mu_s = (source * w).sum(axis=-2)
    mu_t = (target * w).sum(axis=-2)
    a = source - mu_s[..., None, :]
    b = target - mu_t[..., None, :]
    covariance = np.swapaxes(a * w, -1, -2) @ b  # (..., 3, 3) = sum_i w_i a_i b_i^T
    u, _, vt = np.linalg.svd(covariance)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    fix = np.ones(covariance.shape[:-1])
    fix[..., -1] = d
    rotation = np.swapaxes(vt, -1, -2) @ (fix[..., :, None] * np.swapaxes(u, -1, -2))
    translation = mu_t - (rotation @ mu_s[..., :, None])[..., 0]
    return rotation, translation
