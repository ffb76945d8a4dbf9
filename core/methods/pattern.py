"""``pattern``: the missing marker follows the trajectory shape of one or two donor markers (Vicon's Pattern Fill).

For each gap the donors are the chosen markers (``donor_labels``) or, by default, the ``donors``
labelled markers whose distance to the missing one varied least over the take (``rigid``'s distance
statistics) among those seen throughout the gap and on its border samples. Each donor predicts the
marker as the donor's own position plus the offset between them, that offset taken at the observed
samples on each side of the gap and interpolated linearly across it (so the fill meets both
borders); with two donors the predictions are averaged. An edge gap keeps the offset of its one
side. Unlike ``rigid`` it needs only one donor, so it fills where a segment shows fewer than three
markers; the marker moves with its donors but does not turn with them.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral
from typing import ClassVar

import numpy as np

from ..arrays import cache_distance_statistics
from ..constraints import Interval, Labels
from ..fill import EventFill, register_method
from ..gaps import Gap, GapEvent
from ..take import Take
from ._support import empty_answer, event_gaps, rows
from .rigid import distance_std

DONORS = 1


@dataclass(frozen=True)
class PatternOptions:
    """donors: how many donors per gap (1 or 2); donor_labels: the donors chosen by hand (labels of
    the take, best first): the first ``donors`` of them seen throughout the gap are used."""

    _parameter_constraints: ClassVar[dict] = {
        "donors": [Interval(Integral, 1, 2, closed="both")],
        "donor_labels": [Labels(), None],
    }

    donors: int = DONORS
    donor_labels: tuple[str, ...] | None = None


def choose_pattern_donors(take: Take, gap: Gap, count: int, candidates: list[int] | None = None) -> list[int]:
    """Up to ``count`` donors seen on the gap and its border samples: of ``candidates`` in their
    order, else the labelled markers by the std of their distance to the gap's marker."""
    if candidates is None:
        std = distance_std(take, gap.marker)
        candidates = [int(j) for j in np.argsort(std, kind="stable")
                      if np.isfinite(std[j]) and not take.unlabelled[j]]
    lo, hi = max(0, gap.start - 1), min(take.n_frames, gap.stop + 1)
    seen = ~take.missing[lo:hi]
    return [j for j in candidates if j != gap.marker and seen[:, j].all()][:count]


@register_method("pattern", PatternOptions)
def fill_pattern(take: Take, event: GapEvent, prior, options: PatternOptions) -> EventFill:
    """Fill each gap from its donors' trajectories plus an offset interpolated across the gap."""
    candidates = None
    if options.donor_labels is not None:
        unknown = [label for label in options.donor_labels if label not in take.labels]
        if unknown:
            raise ValueError(f"pattern: donor marker(s) {', '.join(unknown)} are not in the take")
        candidates = take.indices(options.donor_labels)
    else:
        cache_distance_statistics(take, event.markers)
    out = empty_answer(event)
    reasons: dict[int, str] = {}
    for column, gap in event_gaps(event):
        donors = choose_pattern_donors(take, gap, options.donors, candidates)
        if not donors:
            reasons[gap.marker] = "pattern: no donor marker is seen throughout the gap and at its borders"
            continue
        borders = [f for f in (gap.start - 1, gap.stop) if 0 <= f < take.n_frames]
        w = (np.arange(1, gap.length + 1) / (gap.length + 1))[:, None]
        predictions = []
        for donor in donors:
            offsets = take.positions[borders, gap.marker] - take.positions[borders, donor]
            offset = offsets[0] if len(borders) == 1 else (1 - w) * offsets[0] + w * offsets[1]
            predictions.append(take.positions[gap.start:gap.stop, donor] + offset)
        out[rows(event, gap), column] = np.mean(predictions, axis=0)
    return EventFill(out, reasons=reasons, method="pattern")
