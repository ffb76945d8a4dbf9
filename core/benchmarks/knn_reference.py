"""The fixed speed reference of the benchmarks: a plain kNN prior with an exact banded solve.

Per gap event: every marker observed throughout the event window (plus ``PAD`` samples each side)
is a feature, in the body frame those markers define (``core.normalise``); the ``K`` nearest
library poses of every window frame are found with a ``scipy.spatial.cKDTree`` (one tree per
visible marker subset, kept for later events); their mean event-marker positions and second
differences (in their body frames, mapped to the query's) are the targets of the energy

    Σ_unknown ||x_t - y_t||² + W_SMOOTH Σ_t ||x_{t+1} - 2 x_t + x_{t-1} - a_t||²,

minimised exactly per marker and coordinate over its unknown samples with
``scipy.linalg.solveh_banded`` (observed samples fixed). Not a fill method of the add-on: it is
the yardstick that ``datadriven`` and ``auto`` are timed against in the same run.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.linalg import solveh_banded
from scipy.spatial import cKDTree

from ..gaps import find_gaps, group_events
from ..normalise import (denormalise, frame_transforms, from_z_up, normalisation_set, normalise, rotate,
                         to_z_up, vertical_axis)

K = 32
PAD = 2
W_SMOOTH = 5.0


def knn_fill(take, library, k: int = K, trees: dict | None = None) -> np.ndarray:
    """Positions of ``take`` with every gap event filled from ``library`` (a ``core.prior.Prior``).

    ``trees``: a dict reused across calls (visible labels -> tree and library body frames).
    """
    trees = {} if trees is None else trees
    up = vertical_axis(take.positions, take.labels)
    positions = to_z_up(take.positions, up)
    out = positions.copy()
    missing = take.missing
    columns = {name: j for j, name in enumerate(library.labels)}
    for event in group_events(find_gaps(missing)):
        w0, w1 = max(0, event.start - PAD), min(take.n_frames, event.stop + PAD)
        markers = [m for m in event.markers if take.labels[m] in columns]
        seen = [m for m in range(take.n_markers) if take.labels[m] in columns and m not in event.markers
                and not missing[w0:w1, m].any()]
        if not markers or not seen:
            continue
        names = tuple(take.labels[m] for m in seen)
        if names not in trees:  # body frames of the library from the same markers as the query's
            nset = normalisation_set(list(library.labels), list(names))
            lib = library.positions.astype(np.float64)
            centres, rotations = frame_transforms(lib, nset)
            feats = normalise(lib[:, [columns[n] for n in names]], centres, rotations)
            trees[names] = (cKDTree(feats.reshape(len(lib), -1)), centres, rotations)
        tree, lib_centres, lib_rotations = trees[names]
        window = positions[w0:w1]
        centres, rotations = frame_transforms(window, normalisation_set(list(take.labels), list(names)))
        query = normalise(window[:, seen], centres, rotations).reshape(w1 - w0, -1)
        _, idx = tree.query(query, k=min(k, library.n_frames))
        idx = idx.reshape(w1 - w0, -1)
        lo, hi = np.maximum(idx - 1, 0), np.minimum(idx + 1, library.n_frames - 1)
        cols = [columns[take.labels[m]] for m in markers]
        body = [normalise(library.positions[f][:, :, cols].astype(np.float64).reshape(-1, len(cols), 3),
                          lib_centres[idx.ravel()], lib_rotations[idx.ravel()]).reshape(idx.shape + (len(cols), 3))
                for f in (lo, idx, hi)]
        pose = denormalise(body[1].mean(axis=1), centres, rotations)
        accel = rotate((body[2] - 2.0 * body[1] + body[0]).mean(axis=1), rotations, inverse=True)
        known = window[:, markers]
        out[w0:w1, markers] = _solve(known, np.isnan(known).any(axis=2), pose, accel)
    return from_z_up(out, up)


def _solve(known: np.ndarray, unknown: np.ndarray, pose: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Exact minimiser of the module's energy, per marker and coordinate, observed samples fixed."""
    n = known.shape[0]
    d2 = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(max(n - 2, 0), n), format="csr")
    smooth = (W_SMOOTH * (d2.T @ d2)).tocsr()
    x = known.copy()
    for m in range(known.shape[1]):
        u = np.flatnonzero(unknown[:, m])
        if not u.size:
            continue
        o = np.flatnonzero(~unknown[:, m])
        b = pose[u, m] + W_SMOOTH * (d2.T @ accel[1:-1, m])[u] - smooth[u][:, o] @ known[o, m]
        sub = (smooth[u][:, u] + sparse.identity(u.size)).todia()
        band = np.zeros((3, u.size))
        for offset in range(3):  # upper form: band[2 - offset, j] = sub[j - offset, j]
            band[2 - offset, offset:] = sub.diagonal(offset)
        x[u, m] = solveh_banded(band, b, lower=False, check_finite=False)
    return x
