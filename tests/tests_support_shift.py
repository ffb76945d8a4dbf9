"""A fake fill method for the speed tests: linear interpolation shifted along x, counting its calls."""
import numpy as np

from core.fill import EventFill
from core.methods._support import empty_answer, event_gaps, rows


def shifted_values(take, event, offset_mm: float) -> np.ndarray:
    """The event's interior gaps interpolated linearly and moved ``offset_mm`` along x (edge gaps NaN)."""
    out = empty_answer(event)
    for column, gap in event_gaps(event):
        if gap.is_edge:
            continue
        a, b = take.positions[gap.start - 1, gap.marker], take.positions[gap.stop, gap.marker]
        f = np.arange(1, gap.length + 1)[:, None] / (gap.length + 1)
        out[rows(event, gap), column] = a + f * (b - a) + np.array([offset_mm, 0.0, 0.0])
    return out


def counted_shift(offset_mm: float, calls: list):
    """A method that records each event's length in ``calls`` and fills linearly, ``offset_mm`` off."""
    def method(take, event, prior=None):
        calls.append(event.stop - event.start)
        return EventFill(shifted_values(take, event, offset_mm))
    return method
