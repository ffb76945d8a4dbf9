"""``rigid``: rigid-body fill from at least three visible donor markers (Vicon rigid body, QTM relational).

Donors (labelled markers only): for CMU41 labels the markers sharing a named segment with the missing
one (the segment model's hint, ``segments.named_mates``) come first; then, for any marker set, the markers whose distance to the
missing marker varied least over the take (standard deviation of the distance up to ``max_std`` mm).
The first ``donors`` of them (default 3) that are visible throughout the gap and not collinear are
used; with fewer than three the gap stays missing with a reason.

Reference frames: the nearest frame before and the nearest after the gap where the missing marker
and its donors are all visible (``references`` > 1 averages the predictions of that many frames per
side). For every gap frame a least-squares rigid transform (Kabsch, proper rotation only) maps the
donors at a reference frame onto the donors at the gap frame and carries the missing marker along;
the predictions from the two sides are blended linearly across the gap. Edge gaps use the one side
there is, so rigid fills them too.

The defaults (3 donors, 1 reference per side) were the most accurate measured
(docs/measurements.md): a 4th donor is less rigid, and skin motion outweighs the noise that more
references would average.

Confidence per sample: ``exp(-rms / 10 mm)`` of the donors' fit residual, so clusters that are not
really rigid report lower confidence.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real
from typing import ClassVar

import numpy as np

from ..arrays import cache_distance_statistics, kabsch, take_distance_statistics
from ..confidence import rigid_confidence
from ..constraints import Interval, Labels
from ..fill import EventFill, register_method
from ..gaps import Gap, GapEvent
from ..segments import named_mates
from ..take import Take
from ._support import empty_answer, event_gaps, rows

DONORS = 3
MAX_STD = 25.0  # mm: markers farther from rigid than this are never donors (beyond segment mates)
REFERENCES = 1  # reference frames per side, nearest the gap first
MIN_SPREAD = 5.0  # mm: donors whose second principal spread is below this are collinear


def distance_std(take: Take, marker: int) -> np.ndarray:
    """Std (mm) over frames of the distance from ``marker`` to every marker; inf if seen together < 3 times."""
    _, std, count = take_distance_statistics(take, marker)
    std = std.copy()
    std[count < 3] = np.inf
    std[marker] = np.inf
    return std


def rank_donors(take: Take, marker: int, max_std: float = MAX_STD) -> list[int]:
    """Candidate donors for ``marker``, best first (segment mates, then by distance std)."""
    std = distance_std(take, marker)
    mates = named_mates(take.labels[marker])
    order = sorted(range(take.n_markers), key=lambda j: (take.labels[j] not in mates, std[j]))
    # Unlabelled points (``*12``) may be different markers over time: never donors.
    return [j for j in order if j != marker and np.isfinite(std[j]) and not take.unlabelled[j]
            and (take.labels[j] in mates or std[j] <= max_std)]


def _spread(points: np.ndarray) -> float:
    """Second singular value of centred points (n, 3): ~0 when they lie on a line."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return float(sv[1]) if len(sv) > 1 else 0.0


def choose_donors(take: Take, gap: Gap, count: int = DONORS, max_std: float = MAX_STD,
                  visible: np.ndarray | None = None, candidates: list[int] | None = None) -> list[int]:
    """Up to ``count`` ranked donors (or of ``candidates``, in order) visible throughout the gap,
    skipping ones collinear with those chosen."""
    visible = ~take.missing if visible is None else visible
    chosen: list[int] = []
    ranked = rank_donors(take, gap.marker, max_std) if candidates is None else [j for j in candidates if j != gap.marker]
    for j in ranked:
        if not visible[gap.start:gap.stop, j].all():
            continue
        trial = chosen + [j]
        if len(trial) == 3:
            both = visible[:, trial].all(axis=1)
            if not both.any() or _spread(take.positions[np.flatnonzero(both)[0], trial]) < MIN_SPREAD:
                continue
        chosen = trial
        if len(chosen) >= count:
            break
    return chosen


def _references(visible_rows: np.ndarray, frames: np.ndarray, count: int) -> np.ndarray:
    """Up to ``count`` frames of ``frames`` (ordered nearest the gap first) where all are visible."""
    return frames[visible_rows[frames]][:count]


def _carry(take: Take, jobs: list[tuple[int, list[int], np.ndarray, slice]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per job (marker, donors, reference frames, gap frames): the marker predicted at the gap frames
    from each reference frame via the donors' rigid motion, averaged over the references, and the
    mean fit rms. One batched rigid fit per donor count for every job and reference (the fits are
    independent)."""
    sources, targets = [], []
    for _, donors, references, frames in jobs:
        target = take.positions[frames, donors]  # (L, donors, 3)
        for reference in references:
            sources.append(np.broadcast_to(take.positions[reference, donors], target.shape))
            targets.append(target)
    fits = _batched_fits(sources, targets)
    out, k = [], 0
    for marker, _, references, _ in jobs:
        values, residuals = [], []
        for reference in references:
            (rotation, translation), source, target = fits[k], sources[k], targets[k]
            moved = source @ np.swapaxes(rotation, -1, -2) + translation[:, None, :]
            residuals.append(np.sqrt(((moved - target) ** 2).sum(axis=2).mean(axis=1)))
            values.append(rotation @ take.positions[reference, marker] + translation)
            k += 1
        out.append((np.mean(values, axis=0), np.mean(residuals, axis=0)))
    return out


def _batched_fits(sources: list[np.ndarray], targets: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``kabsch`` of each (source, target) pair of (L, donors, 3) point sets, in one call per donor
    count (gaps of one event may have different numbers of donors)."""
    fits: list = [None] * len(sources)
    for count in sorted({source.shape[1] for source in sources}):
        group = [k for k, source in enumerate(sources) if source.shape[1] == count]
        rotations, translations = kabsch(np.concatenate([sources[k] for k in group]),
                                         np.concatenate([targets[k] for k in group]))
        stops = np.cumsum([len(targets[k]) for k in group])
        for k, stop in zip(group, stops):
            a = stop - len(targets[k])
            fits[k] = (rotations[a:stop], translations[a:stop])
    return fits


@dataclass(frozen=True)
class RigidOptions:
    """donors: markers per fit (at least 3); max_std: mm, distance std above which a marker is no
    donor (segment mates excepted); references: reference frames per side; donor_labels: the
    donors chosen by hand (labels of the take, best first): then only these are tried, all of
    them at most (the ``donors`` count does not cut them)."""

    _parameter_constraints: ClassVar[dict] = {
        "donors": [Interval(Integral, 3, None, closed="left")],
        "max_std": [Interval(Real, 0, None, closed="left")],
        "references": [Interval(Integral, 1, None, closed="left")],
        "donor_labels": [Labels(), None],
    }

    donors: int = DONORS
    max_std: float = MAX_STD
    references: int = REFERENCES
    donor_labels: tuple[str, ...] | None = None


def _plan_gap(take: Take, gap: Gap, visible: np.ndarray, options: RigidOptions,
              candidates: list[int] | None) -> tuple[list[int], list[np.ndarray]] | str:
    """The gap's donors and reference frames per side (before, after; one side at an edge), or why
    it cannot be filled."""
    max_std = options.max_std
    wanted = options.donors if candidates is None else len(candidates)
    chosen = choose_donors(take, gap, wanted, max_std, visible, candidates)
    if len(chosen) < 3 and candidates is not None:
        return (f"rigid: only {len(chosen)} of the chosen donor markers are visible throughout "
                "the gap and not in a line (need 3)")
    if len(chosen) < 3:
        return (f"rigid: only {len(chosen)} usable donor marker(s) visible throughout the "
                f"gap (need 3 of the same segment or within {max_std:g} mm distance std)")
    complete = visible[:, chosen].all(axis=1) & visible[:, gap.marker]
    count = options.references
    before = _references(complete, np.arange(gap.start - 1, -1, -1), count)
    after = _references(complete, np.arange(gap.stop, take.n_frames), count)
    if len(before) == 0 and len(after) == 0:
        return "rigid: no frame shows this marker together with its donors"
    return chosen, [refs for refs in (before, after) if len(refs)]


@register_method("rigid", RigidOptions)
def fill_rigid(take: Take, event: GapEvent, prior, options: RigidOptions) -> EventFill:
    """Fill each gap from the rigid motion of its donor markers (see module docstring)."""
    candidates = None
    if options.donor_labels is not None:
        unknown = [label for label in options.donor_labels if label not in take.labels]
        if unknown:
            raise ValueError(f"rigid: donor marker(s) {', '.join(unknown)} are not in the take")
        candidates = take.indices(options.donor_labels)
    out = empty_answer(event)
    confidence = np.zeros(out.shape[:2])
    reasons: dict[int, str] = {}
    visible = ~take.missing
    if candidates is None:
        cache_distance_statistics(take, event.markers)
    planned = []  # (column, gap, nearest reference frame per side)
    jobs = []  # (marker, donors, references, gap frames) per side
    for column, gap in event_gaps(event):
        plan = _plan_gap(take, gap, visible, options, candidates)
        if isinstance(plan, str):
            reasons[gap.marker] = plan
            continue
        chosen, sides = plan
        planned.append((column, gap, [refs[0] for refs in sides]))
        jobs.extend((gap.marker, chosen, refs, slice(gap.start, gap.stop)) for refs in sides)
    carried = iter(_carry(take, jobs))
    for column, gap, nearest in planned:
        sides = [(frame, *next(carried)) for frame in nearest]
        if len(sides) == 1:
            value, rms = sides[0][1], sides[0][2]
        else:
            (b, vb, rb), (a, va, ra) = sides
            w = ((np.arange(gap.start, gap.stop) - b) / (a - b))[:, None]
            value = (1 - w) * vb + w * va
            rms = (1 - w[:, 0]) * rb + w[:, 0] * ra
        out[rows(event, gap), column] = value
        confidence[rows(event, gap), column] = rigid_confidence(rms)
    return EventFill(out, confidence=confidence, reasons=reasons, method="rigid")
