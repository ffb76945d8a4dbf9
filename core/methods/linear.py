"""``linear``: straight-line interpolation between the samples either side of each gap."""
from __future__ import annotations

import numpy as np

from ..fill import EventFill, register_method
from ..gaps import GapEvent
from ..take import Take
from ._support import EDGE_REASON, empty_answer, event_gaps, rows


@register_method("linear")
def fill_linear(take: Take, event: GapEvent, prior=None) -> EventFill:
    """Interpolate each gap from the observed samples just before and just after it.

    Edge gaps (no sample on one side) are left missing with a reason.
    """
    out = empty_answer(event)
    reasons: dict[int, str] = {}
    for column, gap in event_gaps(event):
        if gap.is_edge:
            reasons[gap.marker] = EDGE_REASON.format(method="linear interpolation")
            continue
        before = take.positions[gap.start - 1, gap.marker]
        after = take.positions[gap.stop, gap.marker]
        # Fraction of the way from the last observed sample to the next one.
        t = np.arange(1, gap.length + 1, dtype=np.float64) / (gap.length + 1)
        out[rows(event, gap), column] = before + t[:, None] * (after - before)
    return EventFill(out, reasons=reasons, method="linear")
