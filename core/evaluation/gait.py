"""A second marker set for the protocol: Plug-in-Gait + Oxford foot model walking trials (gait_pig)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ..take import Take
from .common import BesideCheckout, data_path, restrict

GAIT_FOLDER = BesideCheckout("../shared/data/gait_pig")
GAIT_FIRST_MARKER = "LFHD"  # the labels before it are Plug-in-Gait model outputs (bone origins, axes)
# Model outputs after the markers: the first of them ends the marker run, as do the labels listed
# under POINT:ANGLES / FORCES / MOMENTS / POWERS.
GAIT_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS")
GAIT_FIRST_OUTPUTS = ("CentreOfMass",)
GAIT_STATIC_FRAMES = 300  # static calibrations: exactly 300 frames, or fewer than GAIT_MIN_FRAMES
GAIT_MIN_FRAMES = 100
GAIT_LENGTHS = (0.5, 1.0, 2.0)
GAIT_LIMBS: dict[str, tuple[str, ...]] = {
    "left_leg": ("LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE"),
    "right_leg": ("RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE"),
    "left_arm": ("LELB", "LWRA", "LWRB", "LFIN"),
    "right_arm": ("RELB", "RWRA", "RWRB", "RFIN"),
}
GAIT_METHODS = ("spline", "rigid", "pca", "datadriven", "auto")


def gait_markers(labels: Sequence[str], outputs: Sequence[str] = ()) -> list[str]:
    """The marker labels of a Plug-in-Gait take: from ``GAIT_FIRST_MARKER`` up to the first model
    output (``GAIT_FIRST_OUTPUTS`` or a label in ``outputs``, the POINT:ANGLES... lists)."""
    if GAIT_FIRST_MARKER not in labels:
        return []
    stop = set(GAIT_FIRST_OUTPUTS) | set(outputs)
    markers = []
    for label in labels[list(labels).index(GAIT_FIRST_MARKER):]:
        if label in stop:
            break
        markers.append(label)
    return markers


def _gait_outputs(path: Path) -> list[str]:
    from .. import c3d_format as fmt

    c3d = fmt.parse(str(path))
    names = []
    for group in GAIT_OUTPUT_GROUPS:
        param = c3d.param("POINT", group)
        names += [n.strip() for n in param.strings()] if param is not None else []
    return names


def subject_of(path: str | Path) -> str:
    """The subject of a gait_pig file name (``HC002D25.c3d`` -> ``HC002``)."""
    return Path(path).stem[:5]


def load_gait(folder: str | Path = GAIT_FOLDER) -> tuple[list[Take], list[str], list[str]]:
    """The walking trials of ``folder`` restricted to the markers every one of them has (in the
    first trial's order); their subjects; one message per skipped file (static trials, no markers)."""
    from ..c3d_io import read_c3d

    folder = data_path(folder, "--gait")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".c3d")
    loaded, skipped = [], []
    for path in files:
        take = read_c3d(path)
        if take.n_frames == GAIT_STATIC_FRAMES or take.n_frames < GAIT_MIN_FRAMES:
            skipped.append(f"{path.name}: skipped (static trial, {take.n_frames} frames)")
            continue
        markers = gait_markers(take.labels, _gait_outputs(path))
        if not markers:
            skipped.append(f"{path.name}: skipped (no {GAIT_FIRST_MARKER} label)")
            continue
        loaded.append((path, take, markers))
    if not loaded:
        raise OSError(f"{folder}: no walking trials with Plug-in-Gait markers")
    common = majority_markers([markers for _, _, markers in loaded])
    takes, subjects = [], []
    for path, take, markers in loaded:
        absent = [m for m in common if m not in markers]
        if absent:
            skipped.append(f"{path.name}: skipped (lacks {', '.join(absent)} of the {len(common)} markers)")
            continue
        takes.append(restrict(take, common))
        subjects.append(subject_of(path))
    return takes, subjects, skipped


def majority_markers(marker_lists: Sequence[Sequence[str]]) -> list[str]:
    """Labels in more than half of the lists, in order of first appearance: the marker set of the
    trials (a few lack a marker; a few label runs carry extra model outputs)."""
    counts: dict[str, int] = {}
    for markers in marker_lists:
        for m in dict.fromkeys(markers):
            counts[m] = counts.get(m, 0) + 1
    return [m for m, n in counts.items() if 2 * n > len(marker_lists)]
