"""Small helpers shared by the fill methods: the event's output array, its gaps and border samples."""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..gaps import Gap, GapEvent


def chosen_donors(take, labels: tuple[str, ...] | None, method: str) -> list[int] | None:
    """The columns of the donor markers chosen by hand (None when none were chosen); a label the take
    does not have is a ``ValueError`` naming the method."""
    if labels is None:
        return None
    unknown = [label for label in labels if label not in take.labels]
    if unknown:
        raise ValueError(f"{method}: donor marker(s) {', '.join(unknown)} are not in the take")
    return take.indices(labels)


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
