"""k-nearest-neighbour search of prior poses (the paper's §4.1 feature space).

Features are the normalised positions of the reliable visible markers (m~ ∧ m), flattened. A scipy
``cKDTree`` over a prior's frames is built once per (feature markers, normalisation markers) and kept
in ``prior.cache`` (least recently used first out), together with every prior frame's body frame, so
that a second gap with the same visible markers costs only the queries.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from .normalise import NormalisationSet, frame_transforms, normalisation_set, normalise, rotate
from .prior import Prior

MAX_TREES = 4  # trees kept per prior; each holds a float64 copy of its features


@dataclass
class Index:
    """Search structure of one prior for one feature / normalisation subset."""

    tree: cKDTree
    centres: np.ndarray  # (frames, 3) body-frame origins of the prior frames
    rotations: np.ndarray  # (frames, 2) heading (cos, sin) of the prior frames
    features: tuple[str, ...]
    nset: NormalisationSet


def features_of(positions: np.ndarray, feature_cols, nset: NormalisationSet, chunk: int = 200_000,
                velocities: Callable[[np.ndarray], np.ndarray] | None = None, velocity_weight: float = 0.0):
    """Normalised feature vectors and the body frames of ``positions`` (frames, markers, 3).

    Features: the normalised positions of ``feature_cols`` (mm), followed, when ``velocity_weight``
    > 0, by their heading-rotated velocities times ``velocity_weight`` (seconds, so also mm);
    ``velocities(frames)`` returns (len(frames), len(feature_cols), 3) velocities in mm/s.
    """
    n = positions.shape[0]
    width = 3 * len(feature_cols) * (2 if velocity_weight > 0 else 1)
    out = np.empty((n, width), dtype=np.float32)
    centres = np.empty((n, 3))
    rotations = np.empty((n, 2))
    for a in range(0, n, chunk):  # chunks bound the float64 temporaries of a million-frame prior
        block = positions[a:a + chunk]
        c, r = frame_transforms(block, nset)
        f = normalise(block[:, feature_cols], c, r).reshape(len(block), -1)
        if velocity_weight > 0:
            v = rotate(velocities(np.arange(a, a + len(block))), r) * velocity_weight
            f = np.concatenate([f, v.reshape(len(block), -1)], axis=1)
        out[a:a + chunk] = f
        centres[a:a + chunk], rotations[a:a + chunk] = c, r
    return out, centres, rotations


def get_index(prior: Prior, features: tuple[str, ...], visible: tuple[str, ...], rate: float | None = None,
              velocity_weight: float = 0.0) -> Index:
    """The (cached) search index of ``prior`` for feature markers ``features``, normalised from ``visible``.

    With ``velocity_weight`` > 0 the features include velocities at resolution ``rate`` (see
    ``features_of``).
    """
    nset = normalisation_set(prior.labels, visible)
    key = ("index", tuple(features), nset, float(velocity_weight), float(rate or 0) if velocity_weight > 0 else 0.0)
    cache: OrderedDict = prior.cache.setdefault("trees", OrderedDict())
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    cols = prior.indices(features)
    velocities = (lambda frames: prior.motion(frames, cols, rate)[1]) if velocity_weight > 0 else None
    data, centres, rotations = features_of(prior.positions, cols, nset, velocities=velocities,
                                           velocity_weight=velocity_weight)
    # balanced_tree=False (sliding midpoint) builds several times faster and queries as fast here.
    tree = cKDTree(data, leafsize=16, balanced_tree=False, compact_nodes=False)
    index = Index(tree, centres, rotations, tuple(features), nset)
    cache[key] = index
    while len(cache) > MAX_TREES:
        cache.popitem(last=False)
    return index


def query(index: Index, feature_points: np.ndarray, k: int, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """k nearest prior frames of query feature vectors: (distances, frame indices), each (queries, k).

    ``feature_points``: (queries, 3 * features) normalised like the index. k is clipped to the
    prior's size.
    """
    k = int(min(k, index.tree.n))
    dist, idx = index.tree.query(np.asarray(feature_points, dtype=np.float64), k=k, workers=workers)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    return dist, idx
