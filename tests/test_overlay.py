"""The overlay's geometry (core.overlay): colours per sample, gap marks, window, low confidence."""
from __future__ import annotations

import numpy as np
import pytest

from core.overlay import METHOD_COLOURS, FillRange, OverlayStyle, method_colour, trajectory_overlay

STYLE = OverlayStyle()


def take(frames=30):
    """Two markers on straight lines; marker 0: 5-9 filled (spline, 0.9), 12-14 unkeyed;
    marker 1: 20-24 filled with low confidence (0.2)."""
    positions = np.zeros((frames, 2, 3))
    positions[:, 0, 0] = np.arange(frames)
    positions[:, 1, 1] = np.arange(frames)
    positions[12:15, 0] = np.nan
    generated = np.zeros((frames, 2), dtype=bool)
    generated[5:10, 0] = True
    generated[20:25, 1] = True
    fills = [FillRange(0, 5, 10, "spline", 0.9), FillRange(1, 20, 25, "auto:datadriven+pca", 0.2)]
    return positions, generated, fills


def colour_of(geometry, marker, sample):
    """The first point drawn for a sample (gap dots come after the sample dots)."""
    hit = np.nonzero((geometry.point_markers == marker) & (geometry.point_samples == sample))[0]
    return tuple(np.round(geometry.point_colours[hit[0]], 4)) if len(hit) else None


def test_every_sample_has_its_colour():
    positions, generated, fills = take()
    g = trajectory_overlay(positions, generated, fills, [0, 1], centre=15, window=15)
    white = tuple(np.float32(STYLE.observed))
    low = STYLE.low_confidence
    spline = tuple(np.float32(METHOD_COLOURS["spline"] + (0.35 + 0.65 * (0.9 - low) / (1 - low),)))
    red = tuple(np.float32(STYLE.low_confidence_colour))
    for sample in range(30):
        expected0 = None if 12 <= sample < 15 else spline if 5 <= sample < 10 else white
        expected1 = red if 20 <= sample < 25 else white
        assert colour_of(g, 0, sample) == (None if expected0 is None else tuple(np.round(expected0, 4)))
        assert colour_of(g, 1, sample) == tuple(np.round(expected1, 4))


def test_unfilled_gap_is_dashed_between_its_neighbours_with_dots_on_them():
    positions, generated, fills = take()
    g = trajectory_overlay(positions, generated, fills, [0], centre=15, window=15)
    gap = np.all(g.point_colours == np.float32(STYLE.gap), axis=1)
    assert sorted(g.point_samples[gap]) == [11, 15]
    dashed = np.all(g.line_colours == np.float32(STYLE.gap), axis=1)
    assert dashed.sum() == 2 * STYLE.dash
    xs = g.lines[dashed, 0]
    assert xs.min() == pytest.approx(11) and 14 < xs.max() < 15  # from sample 11 towards 15, dashed


def test_lines_join_consecutive_keyed_samples_only_and_take_the_filled_end_colour():
    positions, generated, fills = take()
    g = trajectory_overlay(positions, generated, fills, [0], centre=15, window=15)
    solid = ~np.all(g.line_colours == np.float32(STYLE.gap), axis=1)
    starts = g.lines[solid][0::2, 0]
    assert sorted(starts.tolist()) == [s for s in range(29) if not 11 <= s < 15]
    spline_rgb = np.float32(METHOD_COLOURS["spline"])
    into_fill = np.nonzero(starts == 4)[0][0]  # observed 4 -> filled 5
    np.testing.assert_allclose(g.line_colours[solid][2 * into_fill, :3], spline_rgb)


def test_window_clips_samples_and_fills():
    positions, generated, fills = take()
    g = trajectory_overlay(positions, generated, fills, [0, 1], centre=3, window=3)
    assert g.point_samples.min() == 0 and g.point_samples.max() == 6
    assert colour_of(g, 0, 5)[:3] == tuple(np.round(np.float32(METHOD_COLOURS["spline"]), 4))
    edge = trajectory_overlay(positions, generated, fills, [0], centre=29, window=2)
    assert sorted(set(edge.point_samples.tolist())) == [27, 28, 29]


def test_generated_samples_without_a_record_are_grey_and_nothing_selected_draws_nothing():
    positions, generated, _ = take()
    g = trajectory_overlay(positions, generated, [], [0], centre=7, window=2)
    assert colour_of(g, 0, 7) == tuple(np.round(np.float32(METHOD_COLOURS["other"] + (1.0,)), 4))
    empty = trajectory_overlay(positions, generated, [], [], centre=7, window=2)
    assert empty.points.shape == (0, 3) and empty.lines.shape == (0, 3) and empty.point_colours.dtype == np.float32


def test_method_colour_reads_auto_names():
    assert method_colour("auto:pca+spline") == METHOD_COLOURS["pca"]
    assert method_colour("rigid") == METHOD_COLOURS["rigid"]
    assert method_colour("someone else's") == METHOD_COLOURS["other"]


def test_bad_shapes_are_refused():
    positions, generated, fills = take()
    with pytest.raises(ValueError, match="generated"):
        trajectory_overlay(positions, generated[:5], fills, [0], 3, 3)
    with pytest.raises(ValueError, match="window"):
        trajectory_overlay(positions, generated, fills, [0], 3, -1)


def test_a_real_fill_colours_exactly_its_filled_samples():
    from conftest import data_dir
    from core.c3d_io import read_c3d
    from core.fill import fill
    from core.gaps import find_gaps

    original = read_c3d(data_dir("c3d41") / "02_01.c3d")
    m = original.index("LELB")
    holed = original.positions.copy()
    holed[100:140, m] = np.nan
    result = fill(original.with_positions(holed), find_gaps(np.isnan(holed[..., 0])), method="spline")
    report = next(r for r in result.reports if r.marker == "LELB")
    ranges = [FillRange(m, report.start, report.stop, report.method, float(result.confidence[100:140, m].mean()))]
    g = trajectory_overlay(result.positions, result.filled, ranges, [m], centre=120, window=40)
    filled = {s for s in range(80, 161) if colour_of(g, m, s) != tuple(np.round(np.float32(STYLE.observed), 4))}
    assert filled == set(range(100, 140))


def test_red_marks_exactly_the_gaps_core_reports_low_confidence():
    """One threshold: the overlay draws red below the confidence under which core's report and the
    gap list say low confidence."""
    from core.fill import LOW_CONFIDENCE

    assert STYLE.low_confidence == LOW_CONFIDENCE
    positions, generated, _ = take()
    for confidence, red in ((LOW_CONFIDENCE - 0.01, True), (LOW_CONFIDENCE + 0.01, False)):
        g = trajectory_overlay(positions, generated, [FillRange(1, 20, 25, "pca", confidence)], [1], 22, 5)
        colour = colour_of(g, 1, 22)
        assert (colour == tuple(np.round(np.float32(STYLE.low_confidence_colour), 4))) is red


def test_every_fill_method_has_a_colour_of_its_own():
    from core.fill import METHODS

    methods = set(METHODS) - {"auto"}  # auto is drawn in the colour of the method it chose
    assert methods <= set(METHOD_COLOURS), methods - set(METHOD_COLOURS)
    assert len(set(METHOD_COLOURS.values())) == len(METHOD_COLOURS)
