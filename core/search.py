"""k-nearest-neighbour search of prior poses (the paper's §4.1 feature space).

Features are the normalised positions of the reliable visible markers (m~ ∧ m), flattened. A scipy
``cKDTree`` over a prior's frames is built once per (feature markers, normalisation markers) and kept
in ``prior.cache`` (least recently used first out, ``MAX_TREES`` at least and more within
``TREE_BYTES``), together with every prior frame's body frame, so that a second gap with the same
visible markers costs only the queries.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
import numpy as np
from scipy.spatial import cKDTree

from .normalise import NormalisationSet, frame_transforms, normalisation_set, normalise
from .prior import Prior

MAX_TREES = 4  # trees always kept per prior (the last used); each holds a float64 copy of its features
TREE_BYTES = 256 * 2 ** 20  # ... and more of them while all the prior's trees take at most this memory
KEEP_FEATURES_BYTES = 32 * 2 ** 20  # a projected index keeps its full features for re-ranking up to this size
TREES_LOCK = threading.Lock()  # the priors' index caches: events of one fill search on a thread pool
# Frames per block of the feature and PCA arithmetic: temporaries of a few MB are reused by the
# allocator (fresh large arrays cost page faults, on some systems more than the arithmetic).
CHUNK = 8192


@dataclass
class Index:
    """Search structure of one prior for one feature / normalisation subset."""

    tree: cKDTree
    centres: np.ndarray  # (frames, 3) body-frame origins of the prior frames
    rotations: np.ndarray  # (frames, 2) heading (cos, sin) of the prior frames
    features: tuple[str, ...]
    nset: NormalisationSet
    basis: np.ndarray | None = None  # (dims, reduced) PCA projection of the tree, None = full features
    mean: np.ndarray | None = None
    data: np.ndarray | None = None  # full features (float32) for re-ranking when projected, if kept
    positions: np.ndarray | None = None  # the prior's positions (not a copy): features computed when needed
    columns: tuple[int, ...] = ()  # the feature markers' columns of ``positions``

    @property
    def nbytes(self) -> int:
        """Memory held by the index: the tree's data and order, the full features, the body frames."""
        held = self.tree.data.nbytes + self.tree.indices.nbytes + self.centres.nbytes + self.rotations.nbytes
        return int(held + (0 if self.data is None else self.data.nbytes))

    def vectors(self, frames: np.ndarray) -> np.ndarray:
        """The full feature vectors of prior ``frames`` (any shape of indices): frames.shape + (dims,),
        the values the index was built from (a projected index recomputes them from the positions)."""
        frames = np.asarray(frames)
        if self.basis is None:
            return self.tree.data[frames]
        data = self.data  # once: another thread's ``_trim`` may let it go meanwhile
        if data is not None:
            return data[frames]
        flat = frames.ravel()
        points = self.positions[flat[:, None], list(self.columns)]
        c, r = self.centres[flat], self.rotations[flat]
        out = _normalise_float32(points, c, r) if points.dtype == np.float32 else normalise(points, c, r)
        return out.reshape(frames.shape + (-1,))


def features_of(positions: np.ndarray, feature_cols, nset: NormalisationSet, chunk: int = CHUNK,
                transforms: tuple[np.ndarray, np.ndarray] | None = None):
    """Normalised feature vectors (float32, the normalised positions of ``feature_cols`` in mm,
    flattened) and the body frames of ``positions`` (frames, markers, 3). ``transforms``: the body
    frames (centres, rotations) of ``positions`` for ``nset`` when already known."""
    n = positions.shape[0]
    out = np.empty((n, len(feature_cols), 3), dtype=np.float32)
    if transforms is None:
        centres, rotations = np.empty((n, 3)), np.empty((n, 2))
    else:
        centres, rotations = transforms
    for a in range(0, n, chunk):  # blocks bound the temporaries (``CHUNK``)
        block = positions[a:a + chunk]
        if transforms is None:
            centres[a:a + chunk], rotations[a:a + chunk] = frame_transforms(block, nset)
        c, r = centres[a:a + chunk], rotations[a:a + chunk]
        if block.dtype == np.float32:
            out[a:a + chunk] = _normalise_float32(block[:, feature_cols], c, r)
        else:
            out[a:a + chunk] = normalise(block[:, feature_cols], c, r)
    return out.reshape(n, -1), centres, rotations


def _normalise_float32(points: np.ndarray, centres: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """``normalise`` of float32 points, the same float32 values, a coordinate at a time (about twice
    as fast on a prior's frames)."""
    cen = centres.astype(np.float32)
    x = points[..., 0] - cen[:, 0:1]
    y = points[..., 1] - cen[:, 1:2]
    c, s = rotations[:, 0:1], rotations[:, 1:2]
    out = np.empty(points.shape, dtype=np.float32)
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    out[..., 2] = points[..., 2] - cen[:, 2:3]
    return out


try:  # numpy's switch for advising large arrays onto transparent huge pages (private; numpy 1.26 and 2.x)
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:  # pragma: no cover - older numpy
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:
        _set_madvise_hugepage = None


_PAGES_LOCK = threading.Lock()
_pages = {"depth": 0, "previous": True}  # builds under way on any thread, and the setting before the first


@contextmanager
def small_pages():
    """Within the block numpy does not advise its large arrays onto transparent huge pages; the
    setting before the first of overlapping blocks (on any thread) is restored when the last ends.
    An index build allocates several arrays of many MB, each used once: where the kernel compacts
    memory to fault in huge pages (THP ``defrag=madvise``, a common default) that costs more than
    the arithmetic. Only speed depends on it (the setting is process-wide)."""
    if _set_madvise_hugepage is None:
        yield
        return
    with _PAGES_LOCK:
        if _pages["depth"] == 0:
            _pages["previous"] = _set_madvise_hugepage(False)
        _pages["depth"] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _pages["depth"] -= 1
            if _pages["depth"] == 0:
                _set_madvise_hugepage(_pages["previous"])


def principal_axes(sample: np.ndarray, reduce: int, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """The mean (dims,) and the first ``reduce`` principal axes (dims, reduce) of the rows of ``sample``,
    in float64: the eigenvectors of the (dims x dims) covariance (many times cheaper than an SVD of
    the data, the same axes), summed over blocks of ``chunk`` rows so that no float64 copy of the
    sample is made."""
    n = len(sample)
    blocks = [slice(a, a + chunk) for a in range(0, n, chunk)]
    mean = sum(sample[b].sum(axis=0, dtype=np.float64) for b in blocks) / n
    scatter = np.zeros((sample.shape[1], sample.shape[1]))
    for b in blocks:
        centred = sample[b] - mean
        scatter += centred.T @ centred
    _, vectors = np.linalg.eigh(scatter)
    return mean, np.ascontiguousarray(vectors[:, ::-1][:, :reduce])


def project_features(data: np.ndarray, mean: np.ndarray, basis: np.ndarray, chunk: int = CHUNK) -> np.ndarray:
    """(frames, reduce) float32 coordinates of the float32 feature rows ``data`` on ``basis`` about
    ``mean``, a block of ``chunk`` rows at a time."""
    out = np.empty((len(data), basis.shape[1]), dtype=np.float32)
    mean32, basis32 = mean.astype(np.float32), basis.astype(np.float32)
    for a in range(0, len(data), chunk):
        out[a:a + chunk] = (data[a:a + chunk] - mean32) @ basis32
    return out


def get_index(prior: Prior, features: tuple[str, ...], visible: tuple[str, ...], reduce: int | None = None,
              reduce_above: int = 50_000) -> Index:
    """The (cached) search index of ``prior`` for feature markers ``features``, normalised from ``visible``.

    For priors of more than ``reduce_above`` frames and features of more than ``reduce`` dimensions,
    the tree is built over the first ``reduce`` principal components (kd-trees slow down to brute
    force in ~100 dimensions) and ``query`` re-ranks its candidates exactly.
    """
    nset = normalisation_set(prior.labels, visible)
    project = reduce is not None and prior.n_frames > reduce_above and 3 * len(features) > reduce
    key = ("index", tuple(features), nset, reduce if project else None)
    with TREES_LOCK:
        cache: OrderedDict = prior.cache.setdefault("trees", OrderedDict())
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        # Indexes of other features normalised from the same markers share the prior's body frames.
        known = next(((i.centres, i.rotations) for i in cache.values() if i.nset == nset), None)
    with small_pages():  # outside the lock: events on other threads search meanwhile
        index = _build_index(prior, features, nset, reduce if project else None, known)
    with TREES_LOCK:
        index = cache.setdefault(key, index)
        cache.move_to_end(key)
        _trim(cache)
    return index


def held_bytes(prior: Prior) -> int:
    """Memory held by the prior's search indexes (``Index.nbytes``), read under ``TREES_LOCK``."""
    with TREES_LOCK:
        return sum(index.nbytes for index in prior.cache.get("trees", {}).values())


def _trim(cache: OrderedDict) -> None:
    """Keep ``cache`` (least recently used first) within ``TREE_BYTES``: the kept full features go
    first (least recently used first; re-ranking then recomputes them, the same values), then whole
    indexes beyond the last ``MAX_TREES``. A take's gap events search with many visible sets (a
    real occlusion mask: dozens): keeping every tree that fits saves rebuilding them for the next
    events and fills."""
    while sum(i.nbytes for i in cache.values()) > TREE_BYTES:
        keeping = next((i for i in cache.values() if i.data is not None), None)
        if keeping is not None:
            keeping.data = None
        elif len(cache) > MAX_TREES:
            cache.popitem(last=False)
        else:
            break


def _build_index(prior: Prior, features: tuple[str, ...], nset: NormalisationSet, reduce: int | None,
                 known: tuple[np.ndarray, np.ndarray] | None) -> Index:
    """The search index of ``get_index``: over the first ``reduce`` principal components (None: the
    full features); ``known``: the prior's body frames for ``nset`` if already computed."""
    data, centres, rotations = features_of(prior.positions, prior.indices(features), nset, transforms=known)
    basis = mean = kept = None
    if reduce is not None:
        mean, basis = principal_axes(data[:: max(1, len(data) // 20_000)], reduce)
        # Re-ranking reads the full features of the candidates: kept when small, else recomputed.
        kept = data if data.nbytes <= KEEP_FEATURES_BYTES else None
        data = project_features(data, mean, basis)
    # balanced_tree=False (sliding midpoint) builds several times faster and queries as fast here;
    # compact nodes and leaves of 32 cut the time of the k * oversample queries by about a third.
    tree = cKDTree(data, leafsize=32, balanced_tree=False, compact_nodes=True)
    return Index(tree, centres, rotations, tuple(features), nset, basis, mean, kept, prior.positions,
                 tuple(prior.indices(features)))


def query(index: Index, feature_points: np.ndarray, k: int, workers: int = 1,
          oversample: int = 4, eps: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """k nearest prior frames of query feature vectors: (distances, frame indices), each (queries, k).

    ``feature_points``: (queries, 3 * features) normalised like the index. k is clipped to the
    prior's size. A projected index takes ``oversample * k`` candidates in the reduced space and
    returns the k nearest of them by exact full-feature distance; ``eps`` > 0 takes those candidates
    approximately (``cKDTree.query``'s eps: the i-th candidate is within 1 + eps of the true i-th
    nearest in the reduced space), which prunes the tree search much earlier. An index of the full
    features is always searched exactly.
    """
    points = np.asarray(feature_points, dtype=np.float64)
    k = int(min(k, index.tree.n))
    if index.basis is None:
        dist, idx = index.tree.query(points, k=k, workers=workers)
        if k == 1:
            dist, idx = dist[:, None], idx[:, None]
        return dist, idx
    wide = int(min(oversample * k, index.tree.n))
    _, cand = index.tree.query((points - index.mean) @ index.basis, k=wide, eps=eps, workers=workers)
    cand = cand.reshape(len(points), wide)
    exact = np.sqrt(((index.vectors(cand).astype(np.float64) - points[:, None, :]) ** 2).sum(axis=2))
    order = np.argsort(exact, axis=1)[:, :k]
    return np.take_along_axis(exact, order, axis=1), np.take_along_axis(cand, order, axis=1)
