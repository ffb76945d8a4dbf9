"""Body parts for any marker set: CMU41 names, Plug-in-Gait names, else the nearest named marker.

``body_parts(labels, positions=None) -> list[str]``, one of ``PARTS`` per label (``"other"`` when
nothing tells). The parts are those of ``core.markerset.BODY_PARTS``.

1. CMU41 labels: ``core.markerset.body_part``.
2. Plug-in-Gait labels (Vicon's full-body model): the markers (``LASI``, ``LTIB``, ``LFRA`` ...) and
   the model's segment outputs (``HEDO``, ``LFEA``: segment code + Origin/Anterior/Lateral/Proximal).
3. Other labels not placed by 4, when positions are given: the part of the nearest marker with one, if it
   stays within ``NEAR_MM`` (200 mm) of it (median distance over the frames both are seen): squat.c3d's
   ``LIEL`` (inner elbow) sits 64 mm from ``LELB`` and becomes left_arm.
4. (Tried before 3.) With the take's learned segments (``segments``: anything with ``clusters``, tuples of marker
   indices that move rigidly together, as ``core.segments.find_segments`` returns): a marker still
   without a part takes the most common part of its clusters' named members, and the markers of a
   cluster with none named share a part of their own, ``segment_1``, ``segment_2`` ... (in cluster
   order; clusters sharing a marker share the name), so a marker set without known names still
   splits into its rigid segments.
"""
from __future__ import annotations

import numpy as np

from .markerset import BODY_PARTS, body_part as cmu41_part

PARTS: tuple[str, ...] = (*BODY_PARTS, "other")
NEAR_MM = 200.0

_PIG_MARKERS: dict[str, tuple[str, ...]] = {
    "head": ("LFHD", "RFHD", "LBHD", "RBHD"),
    "torso": ("C7", "T10", "CLAV", "STRN", "RBAK", "LBAK", "LSHO", "RSHO"),
    "pelvis": ("LASI", "RASI", "LPSI", "RPSI", "SACR"),
    "left_arm": ("LUPA", "LELB", "LFRA", "LFRM", "LWRA", "LWRB", "LFIN"),
    "right_arm": ("RUPA", "RELB", "RFRA", "RFRM", "RWRA", "RWRB", "RFIN"),
    "left_leg": ("LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE"),
    "right_leg": ("RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE"),
}
# Plug-in-Gait segment outputs: <segment code><O|A|L|P> (origin and three axis points).
_PIG_SEGMENTS: dict[str, str] = {
    "HED": "head", "TRX": "torso", "PEL": "pelvis", "LCL": "torso", "RCL": "torso",
    "LHU": "left_arm", "LRA": "left_arm", "LHN": "left_arm",
    "RHU": "right_arm", "RRA": "right_arm", "RHN": "right_arm",
    "LFE": "left_leg", "LTI": "left_leg", "LFO": "left_leg", "LTO": "left_leg",
    "RFE": "right_leg", "RTI": "right_leg", "RFO": "right_leg", "RTO": "right_leg",
}
_PIG_BY_LABEL = {label: part for part, labels in _PIG_MARKERS.items() for label in labels}


def plug_in_gait_part(label: str) -> str | None:
    """The body part of a Plug-in-Gait marker or segment-output label, or None."""
    if label in _PIG_BY_LABEL:
        return _PIG_BY_LABEL[label]
    if len(label) == 4 and label[3] in "OALP":
        return _PIG_SEGMENTS.get(label[:3])
    return None


def named_part(label: str) -> str | None:
    """The body part the label's name gives (CMU41, then Plug-in-Gait), or None."""
    return cmu41_part(label) or plug_in_gait_part(label)


def _median_distances(positions: np.ndarray, rows: list[int]) -> np.ndarray:
    """(len(rows), markers) median distance over the frames both markers are seen; inf if never."""
    out = np.empty((len(rows), positions.shape[1]))
    for row, u in enumerate(rows):
        med = np.nanmedian(np.linalg.norm(positions - positions[:, [u]], axis=2), axis=0)
        out[row] = np.where(np.isnan(med), np.inf, med)
    return out


def body_parts(labels: list[str], positions: np.ndarray | None = None, near_mm: float = NEAR_MM,
               segments=None) -> list[str]:
    """One of ``PARTS`` (or ``segment_<k>``) per label; see the module docstring for the rules.

    Unnamed markers take the part of the closest marker that has one, closest pair first, so a
    chain of close markers (inner and outer wrist, then the hand) carries the part along."""
    parts = [named_part(label) for label in labels]
    if segments is not None:  # rigid clusters first: they do not leak across joints as distance can
        _from_segments(parts, segments.clusters)
    if positions is not None:
        _nearest_named(parts, positions, near_mm)
    return [part or "other" for part in parts]


def _from_segments(parts: list, clusters) -> None:
    """Rule 4, in place: parts from the named members of each marker's clusters, else per cluster."""
    named = list(parts)
    for m, part in enumerate(named):
        if part is not None:
            continue
        votes = [named[j] for cluster in clusters if m in cluster for j in cluster if named[j] is not None]
        if votes:
            parts[m] = max(sorted(set(votes)), key=votes.count)
    count = 0
    for cluster in clusters:  # clusters sharing a marker share the segment's name
        if any(named[j] is not None for j in cluster) or all(parts[j] is not None for j in cluster):
            continue
        given = [parts[j] for j in cluster if parts[j] is not None]
        if not given:
            count += 1
        name = given[0] if given else f"segment_{count}"
        for j in cluster:
            if parts[j] is None:
                parts[j] = name


def _nearest_named(parts: list, positions, near_mm: float) -> None:
    """Rule 3, in place: unnamed markers take the part of the closest named one, closest pair first."""
    unknown = [i for i, part in enumerate(parts) if part is None]
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[1:] != (len(parts), 3):
        raise ValueError(f"positions must be (frames, {len(parts)}, 3), got {positions.shape}")
    if not unknown or len(unknown) == len(parts):
        return
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # never seen together: all-NaN medians
        distances = _median_distances(positions, unknown)
    named = np.array([part is not None for part in parts])
    open_rows = np.ones(len(unknown), dtype=bool)
    while open_rows.any():
        masked = np.where(open_rows[:, None] & named[None, :], distances, np.inf)
        row, col = np.unravel_index(np.argmin(masked), masked.shape)
        if masked[row, col] > near_mm:
            break
        parts[unknown[row]] = parts[col]
        named[unknown[row]] = True
        open_rows[row] = False
