"""What the viewport overlay draws: vertex and colour arrays for marker trajectories near a frame.

``trajectory_overlay(positions, generated, fills, markers, centre, window) -> OverlayGeometry``.
Pure numpy (the Blender draw handler only uploads the arrays to the GPU), so it is tested headless.

Colours (RGBA; the README tells users what they mean):
- observed samples: white dots joined by a thin white line;
- filled (GENERATED) samples: dots and lines in their method's colour (``METHOD_COLOURS``: Data-driven
  blue, Rigid Body green, PCA violet, Spline orange, Linear yellow, Kinematic tan, Pattern cyan;
  Auto by the method it chose;
  grey when the file says "generated" without naming a method) with alpha rising from 0.35 at
  the low-confidence threshold to 1 at confidence 1;
- low-confidence fills (below ``OverlayStyle.low_confidence``): red at full alpha, whatever the
  method, so they stand out rather than fade;
- unfilled gaps: a dashed magenta line straight across the gap between the samples either side,
  and magenta dots on those two samples (a gap at the take's start or end gets only the dot).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fill import LOW_CONFIDENCE

Colour = tuple[float, float, float, float]

METHOD_COLOURS: dict[str, tuple[float, float, float]] = {
    "datadriven": (0.25, 0.55, 1.0),
    "rigid": (0.25, 0.85, 0.35),
    "pca": (0.70, 0.40, 1.0),
    "spline": (1.0, 0.60, 0.10),
    "linear": (1.0, 0.90, 0.20),
    "kinematic": (0.80, 0.55, 0.35),
    "pattern": (0.20, 0.90, 0.90),
    "other": (0.70, 0.70, 0.70),
}


@dataclass(frozen=True)
class FillRange:
    """Filled samples [start, stop) of one marker (by index), the method and its confidence."""

    marker: int
    start: int
    stop: int
    method: str
    confidence: float


@dataclass(frozen=True)
class OverlayStyle:
    observed: Colour = (1.0, 1.0, 1.0, 0.9)
    low_confidence_colour: Colour = (1.0, 0.12, 0.12, 1.0)
    gap: Colour = (1.0, 0.20, 0.85, 1.0)
    low_confidence: float = LOW_CONFIDENCE  # the threshold below which core reports a gap low confidence
    min_alpha: float = 0.35
    dash: int = 8  # dashes across an unfilled gap


@dataclass(frozen=True)
class OverlayGeometry:
    """float32 arrays for ``gpu`` batches: ``points`` (POINTS), ``lines`` (LINES: vertex pairs).

    ``point_samples`` / ``point_markers`` say which sample and marker each point is (tests, hover)."""

    points: np.ndarray  # (n, 3)
    point_colours: np.ndarray  # (n, 4)
    point_samples: np.ndarray  # (n,) int
    point_markers: np.ndarray  # (n,) int
    lines: np.ndarray  # (2 m, 3)
    line_colours: np.ndarray  # (2 m, 4)


def method_colour(method: str) -> tuple[float, float, float]:
    """The colour of a method name as core reports it (``auto:spline+pca`` -> Spline's)."""
    name = method.split(":", 1)[1] if method.startswith("auto:") else method
    return METHOD_COLOURS.get(name.split("+", 1)[0], METHOD_COLOURS["other"])


def sample_colours(generated: np.ndarray, fills: list[FillRange], style: OverlayStyle = OverlayStyle()) -> np.ndarray:
    """(frames, markers, 4) colour of every sample: observed, or its fill's method / confidence."""
    generated = np.asarray(generated, dtype=bool)
    colours = np.empty(generated.shape + (4,), dtype=np.float32)
    colours[:] = style.observed
    colours[generated] = METHOD_COLOURS["other"] + (1.0,)
    for fill in fills:
        rows = slice(fill.start, fill.stop)
        here = generated[rows, fill.marker]
        if fill.confidence < style.low_confidence:
            rgba = style.low_confidence_colour
        else:
            # The opacity spans [min_alpha, 1] over the confidences that are not low: [low_confidence, 1].
            share = (fill.confidence - style.low_confidence) / max(1e-9, 1.0 - style.low_confidence)
            alpha = style.min_alpha + (1.0 - style.min_alpha) * float(np.clip(share, 0.0, 1.0))
            rgba = method_colour(fill.method) + (alpha,)
        colours[rows, fill.marker][here] = rgba
    return colours


def _dashes(a: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    """Vertex pairs of ``count`` dashes along a -> b (every other of 2 count pieces)."""
    t = np.linspace(0.0, 1.0, 2 * count + 1)[:-1].reshape(count, 2)
    return (a + (b - a) * t[..., None]).reshape(-1, 3)


def _gap_marks(track: np.ndarray, present: np.ndarray, style: OverlayStyle):
    """Dots on the samples either side of each unfilled gap in ``track``, dashes across it."""
    edges = np.diff(present.astype(np.int8))
    starts = np.nonzero(edges == -1)[0]  # last present sample before a gap
    stops = np.nonzero(edges == 1)[0] + 1  # first present sample after a gap
    dots = sorted(set(starts.tolist()) | set(stops.tolist()))
    dashes = [_dashes(track[a], track[b], style.dash) for a in starts for b in stops[stops > a][:1]]
    lines = np.concatenate(dashes) if dashes else np.zeros((0, 3))
    return np.asarray(dots, dtype=int), lines


def trajectory_overlay(positions: np.ndarray, generated: np.ndarray, fills: list[FillRange], markers,
                       centre: int, window: int, style: OverlayStyle = OverlayStyle()) -> OverlayGeometry:
    """Geometry for ``markers`` (indices) over samples [centre - window, centre + window].

    positions: (frames, markers, 3) in display coordinates, NaN where there is no key; generated:
    (frames, markers) True on filled samples; fills: the recorded fills (method, confidence).
    Points: every keyed sample in its colour, then the gap dots (drawn on top)."""
    positions = np.asarray(positions, dtype=np.float64)
    generated = np.asarray(generated, dtype=bool)
    if generated.shape != positions.shape[:2]:
        raise ValueError(f"generated mask {generated.shape} does not match positions {positions.shape[:2]}")
    if window < 0:
        raise ValueError(f"window must be >= 0, got {window}")
    lo, hi = max(0, centre - window), min(positions.shape[0], centre + window + 1)
    shifted = [FillRange(f.marker, max(f.start, lo) - lo, min(f.stop, hi) - lo, f.method, f.confidence)
               for f in fills if f.stop > lo and f.start < hi]
    colours = sample_colours(generated[lo:hi], shifted, style)
    tracks = [_track(positions[lo:hi, m], generated[lo:hi, m], colours[:, m], m, lo, style) for m in markers]
    return OverlayGeometry(*(_concat([t[k] for t in tracks], like) for k, like in enumerate(_EMPTY)))


_EMPTY = (np.zeros((0, 3), np.float32), np.zeros((0, 4), np.float32), np.zeros(0, np.int64),
          np.zeros(0, np.int64), np.zeros((0, 3), np.float32), np.zeros((0, 4), np.float32))


def _concat(chunks: list[np.ndarray], like: np.ndarray) -> np.ndarray:
    return np.concatenate(chunks).astype(like.dtype) if chunks else like


def _track(track: np.ndarray, generated: np.ndarray, colours: np.ndarray, marker: int, lo: int,
           style: OverlayStyle) -> tuple:
    """One marker's points, colours, samples, markers, line vertices and line colours."""
    present = ~np.isnan(track).any(axis=1)
    rows = np.nonzero(present)[0]
    joined = rows[:-1][np.diff(rows) == 1]  # consecutive keyed samples i, i + 1
    # A segment takes the colour of its filled end, so a fill's first and last steps show.
    seg = np.where(generated[joined + 1, None], colours[joined + 1], colours[joined])
    dots, dashes = _gap_marks(track, present, style)
    points = np.concatenate([track[rows], track[dots]])
    point_colours = np.concatenate([colours[rows], np.tile(style.gap, (len(dots), 1))])
    samples = np.concatenate([rows, dots]) + lo
    lines = np.concatenate([track[np.stack([joined, joined + 1], axis=1).reshape(-1)], dashes])
    line_colours = np.concatenate([np.repeat(seg, 2, axis=0), np.tile(style.gap, (len(dashes), 1))])
    return points, point_colours, samples, np.full(len(samples), marker), lines, line_colours
