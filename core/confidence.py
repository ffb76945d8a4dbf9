"""Default per-sample confidence of a fill: high next to observed data, falling deep inside long gaps."""
from __future__ import annotations

import numpy as np

from .gaps import GapEvent


def default_confidence(length: int, rate: float) -> np.ndarray:
    """Confidence along a gap of ``length`` samples: exp(-seconds to the nearest observed sample).

    A fill is most trustworthy next to observed data; half-way through a gap of 2 s it is
    exp(-1) ~ 0.37. Methods with a better estimate (``auto``'s validation error) return their own.
    """
    t = np.arange(length)
    distance = np.minimum(t + 1, length - t) / rate
    return np.exp(-distance)


def event_confidence(event: GapEvent, rate: float) -> np.ndarray:
    """(event frames, event markers): ``default_confidence`` along every gap of the event, 0 elsewhere."""
    out = np.zeros((event.stop - event.start, len(event.markers)))
    column = {m: c for c, m in enumerate(event.markers)}
    for gap in event.gaps:
        out[gap.start - event.start:gap.stop - event.start, column[gap.marker]] = \
            default_confidence(gap.length, rate)
    return out
