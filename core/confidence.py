"""Every per-sample confidence of a fill, in [0, 1], in one place.

A method's answer carries its own confidence where it has an estimate of its error, else ``fill``
uses the default; ``fill`` then multiplies each filled sample's by the plausibility factor:

- ``default_confidence`` / ``event_confidence``: exp(-seconds to the nearest observed sample), for
  methods without an estimate (linear, spline, datadriven);
- ``from_error``: exp(-expected error / scale), for methods that estimate their error in mm: ``rigid``
  (the donors' fit residual, ``RIGID_RESIDUAL_MM``), ``pca`` (``PCA_ERROR_PER_BORDER_ERROR`` times its
  reconstruction error on the bordering observed samples, ``PCA_SCALE_MM``), ``auto`` (the chosen
  candidate's validation error, its ``confidence_scale`` option); ``unvalidated``: what ``auto``
  gives where no trial validated the values;
- ``plausibility_factor``: exp(-range excess / ``VIOLATION_SCALE_MM``) over the take's rigid-pair
  distance ranges (``core.plausible``), times exp(-seconds from the marker's data /
  ``SUPPORT_SECONDS``) in an edge gap where no partner is visible.

The measurements behind the scales: docs/measurements.md.
"""
from __future__ import annotations

import numpy as np

from .gaps import GapEvent

RIGID_RESIDUAL_MM = 10.0  # rigid: fit residual at which confidence is exp(-1)
PCA_ERROR_PER_BORDER_ERROR = 1.5  # pca: error inside the gap per mm of error at its borders
PCA_SCALE_MM = 20.0
VIOLATION_SCALE_MM = 10.0
SUPPORT_SECONDS = 1.0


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


def unvalidated(event: GapEvent, rate: float) -> np.ndarray:
    """Half the default: values no validation trial measured (``auto`` without trials)."""
    return 0.5 * event_confidence(event, rate)


def from_error(error_mm, scale_mm: float):
    """exp(-error / scale): 1 for no expected error, exp(-1) ~ 0.37 at ``scale_mm``."""
    return np.exp(-error_mm / scale_mm)


def pca_confidence(border_error_mm: float) -> float:
    """``pca``: from the reconstruction's mean error on the observed samples bordering the gap, which
    predicts the error inside."""
    return from_error(PCA_ERROR_PER_BORDER_ERROR * border_error_mm, PCA_SCALE_MM)


def rigid_confidence(residual_mm: np.ndarray) -> np.ndarray:
    """``rigid``: from the donors' fit residual, so clusters that are not really rigid score lower."""
    return from_error(residual_mm, RIGID_RESIDUAL_MM)


def plausibility_factor(excess_mm: np.ndarray, partners_visible: np.ndarray, seconds: np.ndarray) -> np.ndarray:
    """How much a filled sample's confidence falls with its range excess and its distance from support."""
    unsupported = np.where(partners_visible == 0, seconds, 0.0)
    return np.exp(-excess_mm / VIOLATION_SCALE_MM) * np.exp(-unsupported / SUPPORT_SECONDS)
