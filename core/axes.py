"""Which of a take's axes points up, and the rotation that makes it Blender's +Z.

``detect_up_axis(positions, labels, hint=None) -> UpAxis``; ``rotation_to_z_up("+Y")`` is the 3x3
rotation R with ``R @ p_file = p_z_up``; ``screen_hint(path)`` reads ``POINT:Y_SCREEN``.

The cues, strongest first (measured on every file of ``../shared/data``: c3d41, real_gaps,
gait_pig, other_sets; ``tests/test_axes.py`` lists the expected answers):
1. ``labels``: head- and shoulder-level markers (``*FHD``, ``C7``, ``CLAV``, ``*SHO`` ...) sit above
   foot markers (``*HEE``, ``*TOE``, ``*ANK``, ``*MT5`` ...), or above the pelvis, or the pelvis above
   the feet: the median over frames of their mean difference points up. Taken when one axis holds
   at least 80 % of that vector and it is at least 300 mm long.
2. ``floor``: the lowest marker of each frame stays on one level near the lab origin (floors are
   calibrated at 0): along exactly one signed axis the per-frame minimum has a median within
   150 mm of 0 and a 10-90 % spread under 100 mm. It overrides the labels when both exist and
   disagree *and* the hint (if any) does not side with the labels: a body lying or rolling on the
   floor (real_gaps/03_rolling.c3d, PronetoRun01.c3d) has its head beside its feet, not above them.
3. ``hint``: ``POINT:Y_SCREEN`` (the axis the recording software draws upwards), when the data
   give no answer. It is only a display setting: 03_rolling.c3d says ``-Z`` with its floor at
   z = 0 mm and the body above it.
4. ``spread``: the axis of the largest median per-frame extent of the markers (a standing body is
   taller than it is wide), sign from the side the head markers are on, else from the floor side
   (the steadier end); ``sure`` is False for this cue. A wheelchair racer
   (real_gaps/kinematics_racing_full.c3d: head, arms and chair markers, no feet, pelvis or floor)
   gets +X, head up, where the floor side said -X.
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

import numpy as np

AXES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")

_HEAD = re.compile(r"(HD\d*$|HEAD|GLAB|ARIEL|VERTEX|^C7$|CV7|CLAV|SHO|SHL|ACROMION|AC$)")
_FOOT = re.compile(r"((^|[LR])HEE|TOE|ANK|ANL|MT\d|MTP|CAL|FCC|FM\d|MAL|FOOT|FT[BMF]$|META)")
_PELVIS = re.compile(r"(ASI|PSI|SACR|FWT|BWT|IAS|IPS|PV[UL][LR])")
_MODEL_OUTPUT = re.compile(r"(ANGLES?|FORCES?|MOMENTS?|POWERS?)$")  # Plug-in-Gait outputs, not markers

MIN_SHARE = 0.8  # labels cue: fraction of the head-feet vector along one axis
MIN_HEIGHT = 300.0  # mm, labels cue: shortest head-feet (or pelvis) difference
FLOOR_LEVEL = 150.0  # mm, floor cue: |median per-frame minimum|
FLOOR_SPREAD = 100.0  # mm, floor cue: 10-90 % range of the per-frame minimum
HEAD_OFFSET = 100.0  # mm, spread cue: head markers this far along the axis from the body's mean give the sign


@dataclass(frozen=True)
class UpAxis:
    """The file axis that points up (``"+Y"``), the cue that decided it, and whether it is sure."""

    axis: str
    cue: str  # "labels", "floor", "hint", "spread", "given"
    sure: bool = True

    @property
    def rotation(self) -> np.ndarray:
        return rotation_to_z_up(self.axis)


def unit_vector(axis: str) -> np.ndarray:
    """``"-Y"`` -> (0, -1, 0)."""
    if axis not in AXES:
        raise ValueError(f"up axis must be one of {', '.join(AXES)}, got {axis!r}")
    v = np.zeros(3)
    v["XYZ".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return v


def rotation_to_z_up(axis: str) -> np.ndarray:
    """The smallest rotation taking ``axis`` to +Z (a quarter turn about X or Y; half a turn about X
    for -Z), so the other horizontal axis stays where it was. ``R @ p`` maps file to Z-up."""
    u = unit_vector(axis)
    z = np.array([0.0, 0.0, 1.0])
    if u[2] == 1.0:
        return np.eye(3)
    if u[2] == -1.0:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(u, z)  # unit length: u and z are orthogonal here
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + cross + cross @ cross  # Rodrigues at 90 degrees


def _axis_name(index: int, sign: float) -> str:
    return ("+" if sign >= 0 else "-") + "XYZ"[index]


def _clean(label: str) -> str:
    return re.sub(r"[^A-Z0-9]", "", label.rsplit(":", 1)[-1].upper())


def _members(names: list[str], pattern: re.Pattern) -> list[int]:
    return [i for i, name in enumerate(names) if pattern.search(name) and not _MODEL_OUTPUT.search(name)]


def labels_cue(positions: np.ndarray, labels: list[str]) -> str | None:
    """Up from head-above-feet (or -pelvis, or pelvis-above-feet) markers, or None."""
    names = [_clean(label) for label in labels]
    head, foot, pelvis = (_members(names, p) for p in (_HEAD, _FOOT, _PELVIS))
    pairs = [(head, foot), (head, pelvis), (pelvis, foot)]
    upper, lower = next(((a, b) for a, b in pairs if a and b), (None, None))
    if upper is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # frames with none of a group seen
        diff = np.nanmean(positions[:, upper], axis=1) - np.nanmean(positions[:, lower], axis=1)
    seen = ~np.isnan(diff).any(axis=1)
    if not seen.any():
        return None
    v = np.median(diff[seen], axis=0)
    length = float(np.linalg.norm(v))
    index = int(np.argmax(np.abs(v)))
    if length < MIN_HEIGHT or abs(v[index]) < MIN_SHARE * length:
        return None
    return _axis_name(index, v[index])


def _frame_extremes(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame minimum and maximum along each axis over frames with at least 3 markers seen."""
    seen = ~np.isnan(positions[..., 0])
    p = positions[seen.sum(axis=1) >= 3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmin(p, axis=1), np.nanmax(p, axis=1)


def floor_cue(lowest: np.ndarray, highest: np.ndarray) -> str | None:
    """The one signed axis whose per-frame lowest marker stays near 0 on a steady level, or None."""
    if len(lowest) == 0:
        return None
    found = []
    for index in range(3):
        for sign, low in ((1.0, lowest[:, index]), (-1.0, -highest[:, index])):
            q10, q50, q90 = np.percentile(low, [10, 50, 90])
            if abs(q50) < FLOOR_LEVEL and q90 - q10 < FLOOR_SPREAD:
                found.append(_axis_name(index, sign))
    return found[0] if len(found) == 1 else None


def spread_cue(lowest: np.ndarray, highest: np.ndarray, head_offset: np.ndarray | None = None) -> str | None:
    """The axis of the largest median per-frame extent; up is the side the head markers are on
    (``head_offset``: their median offset from the frame's mean marker, when at least
    ``HEAD_OFFSET`` along that axis), else the side away from the steadier end."""
    if len(lowest) == 0:
        return None
    index = int(np.argmax(np.median(highest - lowest, axis=0)))
    if head_offset is not None and abs(head_offset[index]) >= HEAD_OFFSET:
        return _axis_name(index, head_offset[index])
    low_range = np.subtract(*np.percentile(lowest[:, index], [90, 10]))
    high_range = np.subtract(*np.percentile(highest[:, index], [90, 10]))
    return _axis_name(index, 1.0 if low_range <= high_range else -1.0)


def head_offset(positions: np.ndarray, labels: list[str]) -> np.ndarray | None:
    """The median over frames of the head markers' mean minus every marker's mean (mm, 3,), or None
    without head markers seen (a seated body with no feet or pelvis markers still has its head on top)."""
    head = _members([_clean(label) for label in labels], _HEAD)
    if not head:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # frames with no head marker seen
        diff = np.nanmean(positions[:, head], axis=1) - np.nanmean(positions, axis=1)
    seen = ~np.isnan(diff).any(axis=1)
    return np.median(diff[seen], axis=0) if seen.any() else None


def detect_up_axis(positions: np.ndarray, labels: list[str], hint: str | None = None) -> UpAxis:
    """The up axis of a take (positions (frames, markers, 3) in the file's axes, NaN = missing);
    see the module docstring for the cues. Returns +Z (``cue="default"``, not sure) without data."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[1] != len(labels):
        raise ValueError(f"positions must be (frames, {len(labels)}, 3), got {positions.shape}")
    if hint is not None and hint not in AXES:
        raise ValueError(f"hint must be one of {', '.join(AXES)} or None, got {hint!r}")
    if positions.shape[0] == 0 or positions.shape[1] == 0:
        return UpAxis("+Z", "default", sure=False)
    by_labels = labels_cue(positions, labels)
    lowest, highest = _frame_extremes(positions)
    by_floor = floor_cue(lowest, highest)
    if by_labels is not None:
        labels_lie = by_floor is not None and by_floor[1] != by_labels[1] and hint != by_labels
        return UpAxis(by_floor, "floor") if labels_lie else UpAxis(by_labels, "labels")
    if by_floor is not None:
        return UpAxis(by_floor, "floor")
    if hint is not None:
        return UpAxis(hint, "hint")
    by_spread = spread_cue(lowest, highest, head_offset(positions, labels))
    if by_spread is not None:
        return UpAxis(by_spread, "spread", sure=False)
    return UpAxis("+Z", "default", sure=False)


def parse_screen_axis(text: str) -> str | None:
    """``"+Z"``, ``"z"``, ``" -Y "`` -> the axis name; None for anything else."""
    text = text.strip().upper()
    if len(text) == 1:
        text = "+" + text
    return text if text in AXES else None


def screen_hint(path) -> str | None:
    """The file's ``POINT:Y_SCREEN`` as an axis name, or None when absent or unreadable."""
    from . import c3d_format as fmt
    from .errors import C3DError

    try:
        param = fmt.parse(path).param("POINT", "Y_SCREEN")
    except (C3DError, OSError, ValueError):
        return None
    if param is None or param.type != fmt.CHAR:
        return None
    return parse_screen_axis(param.string())
