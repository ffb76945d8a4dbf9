"""``spline``: a cubic through the gap's borders, shaped by a spline through a window of observed samples.

Like QTM's polynomial fill and Vicon's Woltring fill, a not-a-knot cubic spline is fitted to the
observed samples nearest the gap (``window`` each side, within ``span`` seconds); the fill is the
cubic Hermite curve through the two border samples with that spline's velocities there. For gaps up
to ``damp_after`` seconds this *is* a cubic spline fill (a cubic is reproduced exactly). With less
data near the gap it falls back gracefully: three samples give a parabola, two a straight line.

Over long gaps a spline keeps extrapolating the border velocity and curvature and goes wild (worse
than linear, docs/measurements.md). So beyond ``damp_after`` the border velocities' deviation from the straight line decays
inside the gap with time constant ``tau = damping / (T - damp_after)`` (T the gap's seconds): the
fill leaves the data with the right velocity, then relaxes to the line between the borders.
``damping=None`` gives the undamped spline.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real
from typing import ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from ..constraints import Interval
from ..fill import EventFill, register_method
from ..gaps import GapEvent
from ..take import Take
from ._support import EDGE_REASON, empty_answer, event_gaps, observed_after, observed_before, rows

WINDOW = 3  # observed samples each side
SPAN = 1.0  # seconds: never reach further than this for window samples
DAMP_AFTER = 0.5  # seconds: gaps up to this long get the plain cubic
DAMPING = 0.15  # s^2: tau = DAMPING / (T - DAMP_AFTER); tuned on c3d41 at 30 Hz (docs/measurements.md)


def border_velocities(times: np.ndarray, values: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities at ``t0`` and ``t1`` of the not-a-knot spline through (times, values); values (n, 3)."""
    if len(times) == 2:
        slope = (values[1] - values[0]) / (times[1] - times[0])
        return slope, slope
    curve = CubicSpline(times, values, axis=0, bc_type="not-a-knot")
    return curve(t0, 1), curve(t1, 1)


def damped_hermite(p0, p1, v0, v1, t: np.ndarray, duration: float, tau: float | None) -> np.ndarray:
    """Curve from p0 (t=0, velocity v0) to p1 (t=duration, velocity v1) at times ``t``.

    tau=None: the cubic Hermite curve. Otherwise each border's velocity deviation from the chord is
    carried into the gap by ``tau * (1 - exp(-t / tau))`` instead of ``t`` (same value and slope at
    the border, bounded by tau deep inside), so long gaps relax to the chord.
    """
    chord = (p1 - p0) / duration
    s = t / duration
    from_start = t if tau is None else tau * -np.expm1(-t / tau)
    from_stop = (duration - t) if tau is None else tau * -np.expm1(-(duration - t) / tau)
    g0 = from_start * (1 - s) ** 2
    g1 = -from_stop * s ** 2
    return p0 + chord * t[:, None] + (v0 - chord) * g0[:, None] + (v1 - chord) * g1[:, None]


@dataclass(frozen=True)
class SplineOptions:
    """window: observed samples each side; span: seconds the window may reach; damp_after: gaps up to
    this many seconds get the plain cubic; damping: s², None for the undamped spline."""

    _parameter_constraints: ClassVar[dict] = {
        "window": [Interval(Integral, 1, None, closed="left")],
        "span": [Interval(Real, 0, None, closed="neither")],
        "damp_after": [Interval(Real, 0, None, closed="left")],
        "damping": [Interval(Real, 0, None, closed="neither"), None],
    }

    window: int = WINDOW
    span: float = SPAN
    damp_after: float = DAMP_AFTER
    damping: float | None = DAMPING


@register_method("spline", SplineOptions)
def fill_spline(take: Take, event: GapEvent, prior, options: SplineOptions) -> EventFill:
    """Fill each interior gap with a windowed cubic spline, relaxing to a line over long gaps."""
    window = options.window
    damping, damp_after = options.damping, options.damp_after
    span_samples = max(window, int(round(options.span * take.rate)))
    out = empty_answer(event)
    reasons: dict[int, str] = {}
    for column, gap in event_gaps(event):
        if gap.is_edge:
            reasons[gap.marker] = EDGE_REASON.format(method="spline interpolation")
            continue
        # Visibility of this marker near the gap only: the whole take's mask per event made long
        # takes with many gaps quadratic.
        lo, hi = max(0, gap.start - span_samples), min(take.n_frames, gap.stop + span_samples)
        visible = ~np.isnan(take.positions[lo:hi, gap.marker]).any(axis=1)
        known = lo + np.concatenate([observed_before(visible, gap.start - lo, window, span_samples),
                                     observed_after(visible, gap.stop - lo, window, span_samples)])
        # Times in seconds from the last observed sample before the gap.
        times = (known - (gap.start - 1)) / take.rate
        duration = (gap.length + 1) / take.rate
        v0, v1 = border_velocities(times, take.positions[known, gap.marker], 0.0, duration)
        tau = None
        if damping is not None and duration > damp_after:
            tau = damping / (duration - damp_after)
        t = np.arange(1, gap.length + 1) / take.rate
        p0, p1 = take.positions[gap.start - 1, gap.marker], take.positions[gap.stop, gap.marker]
        out[rows(event, gap), column] = damped_hermite(p0, p1, v0, v1, t, duration, tau)
    return EventFill(out, reasons=reasons, method="spline")
