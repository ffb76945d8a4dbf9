"""Per-frame body normalisation: translation and rotation about the vertical axis from visible markers.

Every frame is expressed in a body frame whose origin is the horizontal centre of the visible
torso / pelvis / head markers (height is kept: crouching and lying are part of a pose) and whose +x
axis points along the body's left direction (the sum of left-minus-right vectors of visible marker
pairs, projected on the ground plane). Query and prior frames are normalised from the *same* marker
subset (``NormalisationSet``), so both sides see the same transform definition.

Axes: the c3d41 takes are Z-up. ``vertical_axis`` detects the vertical axis from head and foot
markers when present (the axis of the largest mean head-minus-foot offset), else assumes Z.
``to_z_up`` / ``from_z_up`` are cyclic axis permutations (proper rotations) so that everything
downstream works in Z-up coordinates.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

# Markers fixed to the trunk: their centre and left-right direction define the body frame.
TRUNK: frozenset[str] = frozenset({
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC",
    "LSHO", "RSHO", "LFWT", "RFWT", "LBWT", "RBWT",
})
HEAD_MARKERS = ("LFHD", "RFHD", "LBHD", "RBHD")
FOOT_MARKERS = ("LANK", "RANK", "LHEE", "RHEE", "LTOE", "RTOE")
# Front-minus-back pairs, used for the heading when no left/right pair is visible.
FRONT_BACK = (("CLAV", "C7"), ("STRN", "T10"), ("LFHD", "LBHD"), ("RFHD", "RBHD"),
              ("LFWT", "LBWT"), ("RFWT", "RBWT"))


def vertical_axis(positions: np.ndarray, labels) -> int:
    """Index (0, 1, 2) of the vertical axis: the axis of the largest mean head-minus-foot offset.

    Falls back to 2 (Z-up, as in the c3d41 takes) when head or foot markers are absent or never
    visible together.
    """
    labels = list(labels)
    head = [labels.index(n) for n in HEAD_MARKERS if n in labels]
    foot = [labels.index(n) for n in FOOT_MARKERS if n in labels]
    if not head or not foot:
        return 2
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN frames
        offset = np.nanmean(np.nanmean(positions[:, head], axis=1) - np.nanmean(positions[:, foot], axis=1), axis=0)
    if not np.all(np.isfinite(offset)):
        return 2
    return int(np.argmax(np.abs(offset)))


def to_z_up(points: np.ndarray, up: int) -> np.ndarray:
    """Cyclically permute the last axis so that axis ``up`` becomes Z (a proper rotation)."""
    return points if up == 2 else np.roll(points, 2 - up, axis=-1)


def from_z_up(points: np.ndarray, up: int) -> np.ndarray:
    """Inverse of ``to_z_up``."""
    return points if up == 2 else np.roll(points, up - 2, axis=-1)


@dataclass(frozen=True)
class NormalisationSet:
    """Which markers (indices into the label list) define the body frame.

    centre: markers whose horizontal mean is the origin.
    pairs: (a, b) index pairs whose horizontal a - b vectors, summed, give the heading.
    turn: the heading vector is rotated by -90 degrees first (True for front-back pairs, so that
        the result still points to the body's left).
    """

    centre: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]
    turn: bool = False


def normalisation_set(labels, visible) -> NormalisationSet:
    """The body-frame definition from the visible markers (labels) of a query.

    Centre: visible trunk markers, else every visible marker. Heading: visible left/right pairs
    (``Lxxx``/``Rxxx``) among trunk markers, else among all visible markers, else front/back trunk
    pairs; with none of these the frame is not rotated.
    """
    labels = list(labels)
    visible = [v for v in visible if v in labels]
    if not visible:
        raise ValueError("no visible marker to normalise frames with")
    trunk = [v for v in visible if v in TRUNK]
    centre = tuple(labels.index(v) for v in (trunk or visible))
    for pool in (trunk, visible):
        pairs = tuple((labels.index(v), labels.index("R" + v[1:])) for v in pool
                      if v.startswith("L") and "R" + v[1:] in pool)
        if pairs:
            return NormalisationSet(centre, pairs, False)
    pairs = tuple((labels.index(a), labels.index(b)) for a, b in FRONT_BACK if a in visible and b in visible)
    return NormalisationSet(centre, pairs, True)


def frame_transforms(positions: np.ndarray, nset: NormalisationSet) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame body frames of Z-up ``positions`` (frames, markers, 3).

    Returns ``centres`` (frames, 3) with zero height and ``rotations`` (frames, 2) = (cos, sin) of the
    heading angle. Frames whose heading vector vanishes get angle 0.
    """
    positions = np.asarray(positions)
    n = positions.shape[0]
    centres = np.zeros((n, 3), dtype=np.float64)
    centres[:, :2] = positions[:, list(nset.centre), :2].mean(axis=1)
    rotations = np.zeros((n, 2), dtype=np.float64)
    rotations[:, 0] = 1.0
    if nset.pairs:
        a = [p[0] for p in nset.pairs]
        b = [p[1] for p in nset.pairs]
        d = (positions[:, a, :2].astype(np.float64) - positions[:, b, :2]).sum(axis=1)
        if nset.turn:  # front direction -> left direction (rotate by +90 degrees about Z)
            d = np.stack([-d[:, 1], d[:, 0]], axis=1)
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = norm > 1e-9
        rotations[ok] = d[ok] / norm[ok, None]
    return centres, rotations


def rotate(vectors: np.ndarray, rotations: np.ndarray, inverse: bool = False) -> np.ndarray:
    """Rotate (frames, ..., 3) vectors by minus the heading (world -> body), or back if ``inverse``."""
    c = rotations[:, 0].reshape((-1,) + (1,) * (vectors.ndim - 2))
    s = rotations[:, 1].reshape(c.shape)
    if inverse:
        s = -s
    x, y = vectors[..., 0], vectors[..., 1]
    out = np.empty(np.broadcast_shapes(vectors.shape), dtype=np.result_type(vectors, np.float32))
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    out[..., 2] = vectors[..., 2]
    return out


def normalise(points: np.ndarray, centres: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """World -> body frame for (frames, markers, 3) points."""
    return rotate(points - centres[:, None, :].astype(points.dtype), rotations)


def denormalise(points: np.ndarray, centres: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Body -> world frame for (frames, markers, 3) points (inverse of ``normalise``)."""
    return rotate(points, rotations, inverse=True) + centres[:, None, :]
