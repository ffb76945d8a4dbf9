"""Samples a fill generated survive a C3D round trip (issue 10 item 5, the C3D side): residual word 0
on filled samples, -1 on missing ones, the ranges in the MOCAP_GAPFILL group; read back from the
group, or from residual 0 in files that also hold measured samples with residual > 0."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir
from core import fill, read_c3d, write_c3d
from core import c3d_format as fmt
from core.c3d_io import FILL_GROUP
from core.take import FilledRange, filled_ranges


def _filled_take(path, markers=(3, 10, 20), start=100, stop=160):
    """A real take with a gap cut in a few markers, filled by linear interpolation; the ranges carry
    the take's own marking (from its residuals) plus the new fills."""
    take = read_c3d(path)
    positions = take.positions.copy()
    positions[start:stop, list(markers)] = np.nan
    holed = take.with_positions(positions)
    result = fill(holed, method="linear")
    new = filled_ranges(take.labels, result.filled, "linear", result.confidence)
    return holed.with_positions(result.positions, filled=take.filled + new), result


def _ezc3d_marks(path):
    ezc3d = pytest.importorskip("ezc3d")
    meta = ezc3d.c3d(str(path))["data"]["meta_points"]
    residual = meta["residuals"][0].T  # (frames, points)
    cameras = np.moveaxis(meta["camera_masks"], (0, 1, 2), (2, 1, 0)).any(axis=2)
    return residual, cameras


@pytest.mark.parametrize("name", ["02_01.c3d", "135_02.c3d"])
def test_filled_samples_get_residual_zero_and_camera_mask_zero(name, tmp_path):
    """02_01 measures residuals (> 0); 135_02 stores 0 everywhere: both mark exactly the fills."""
    take, result = _filled_take(data_dir("c3d41") / name)
    out = tmp_path / name
    write_c3d(take, out)
    residual, cameras = _ezc3d_marks(out)
    generated = take.generated
    assert result.filled.any() and (generated >= result.filled).all()
    assert (residual[generated] == 0).all() and not cameras[generated].any()
    measured = ~take.missing & ~generated
    if name == "02_01.c3d":
        assert (residual[measured] > 0).all()  # the measured words come through
    assert (residual[take.missing] == -1).all()
    words = fmt.parse(out).raw_points()[..., 3]
    assert (words[generated] == 0).all() and (words[take.missing] == -1).all()


@pytest.mark.parametrize("name", ["02_01.c3d", "135_02.c3d"])
def test_read_back_gives_the_generated_samples_and_ranges(name, tmp_path):
    take, _ = _filled_take(data_dir("c3d41") / name)
    out = tmp_path / name
    write_c3d(take, out)
    back = read_c3d(out)
    np.testing.assert_array_equal(back.generated, take.generated)
    assert FILL_GROUP in fmt.parse(out).groups
    linear = [r for r in back.filled if r.method == "linear"]
    assert [(r.marker, r.start, r.stop) for r in linear] == [(r.marker, r.start, r.stop)
                                                             for r in take.filled if r.method == "linear"]
    assert all(0 < r.confidence <= 1 for r in linear)
    again = tmp_path / f"again_{name}"  # read -> write keeps the marking
    write_c3d(back, again)
    np.testing.assert_array_equal(read_c3d(again).generated, take.generated)


def test_files_with_residual_zero_everywhere_are_all_measured():
    take = read_c3d(data_dir("c3d41") / "135_02.c3d")
    assert (fmt.parse(take.source_path).raw_points()[..., 3] == 0).all()
    assert take.filled == () and not take.generated.any()


def test_residual_zero_among_measured_residuals_reads_as_generated_float():
    path = data_dir("c3d41") / "02_01.c3d"
    words = fmt.parse(path).raw_points()[..., 3]
    take = read_c3d(path)
    np.testing.assert_array_equal(take.generated, (words == 0) & ~take.missing)
    assert all(r.method == "" and np.isnan(r.confidence) for r in take.filled)


def test_residual_zero_among_measured_residuals_reads_as_generated_integer(tmp_path):
    """Integer storage: the residual word is an int16 after x, y, z."""
    path = data_dir("formats") / "c3d_org" / "Sample02" / "pc_int.c3d"
    c3d = fmt.parse(path)
    assert not c3d.is_float
    data = bytearray(c3d.buffer)
    marked = np.zeros((c3d.n_frames, c3d.n_points), dtype=bool)
    words = c3d.raw_points()[..., 3]
    marked[(words == 0)] = True
    for frame, point in [(10, 2), (11, 2), (12, 2), (40, 7)]:
        assert words[frame, point] > 0
        at = c3d.data_offset + 2 * (frame * c3d.values_per_frame + 4 * point + 3)
        data[at:at + 2] = b"\x00\x00"
        marked[frame, point] = True
    out = tmp_path / "int_marked.c3d"
    out.write_bytes(bytes(data))
    take = read_c3d(out)
    np.testing.assert_array_equal(take.generated, marked & ~take.missing)
    assert FilledRange(take.labels[2], 10, 13) in take.filled


def test_many_ranges_use_several_parameters_and_round_trip(tmp_path):
    take = read_c3d(data_dir("c3d41") / "135_02.c3d")
    ranges = tuple(FilledRange(take.labels[k % take.n_markers], 10 * k, 10 * k + 3, f"m{k % 3}", 0.5)
                   for k in range(300))
    out = tmp_path / "many.c3d"
    write_c3d(take.with_positions(take.positions, filled=ranges), out)
    group = fmt.parse(out).groups[FILL_GROUP]
    assert group.params["RANGES"].dims == (5, 255) and group.params["RANGES2"].dims == (5, 45)
    back = read_c3d(out)
    assert sorted(back.filled, key=lambda r: (r.start, r.marker)) == sorted(ranges, key=lambda r: (r.start, r.marker))


def test_ranges_too_many_for_the_parameter_section_fall_back_to_residuals(tmp_path):
    take = read_c3d(data_dir("c3d41") / "135_02.c3d")
    ranges = tuple(FilledRange(take.labels[k % take.n_markers], k // take.n_markers * 2,
                               k // take.n_markers * 2 + 1, "linear", 0.5) for k in range(100_000))
    out = tmp_path / "overflow.c3d"
    notes = write_c3d(take.with_positions(take.positions, filled=ranges), out)
    assert any("do not fit the parameter section" in note for note in notes)
    assert FILL_GROUP not in fmt.parse(out).groups
    words = fmt.parse(out).raw_points()[..., 3]
    assert (words[take.with_positions(take.positions, filled=ranges).generated] == 0).all()


def test_a_stale_group_of_the_template_is_replaced(tmp_path):
    take = read_c3d(data_dir("c3d41") / "02_01.c3d")
    marked = tmp_path / "marked.c3d"
    write_c3d(take.with_positions(take.positions, filled=(FilledRange(take.labels[0], 5, 9, "linear", 0.9),)), marked)
    back = read_c3d(marked)
    out = tmp_path / "cleared.c3d"
    write_c3d(back.with_positions(back.positions, filled=()), out)
    assert FILL_GROUP not in fmt.parse(out).groups


@pytest.mark.parametrize("name", ["02_01.c3d", "135_02.c3d"])
def test_fills_without_ranges_are_still_marked(name, tmp_path):
    """A fill written without ranges (``with_positions(result.positions)``): the samples the template
    had a gap at are generated too -- by residual alone where the file measures residuals (its
    parameters then stay as they were), else through the group."""
    take = read_c3d(data_dir("c3d41") / name)
    positions = take.positions.copy()
    positions[50:90, [2, 5]] = np.nan
    holed_path = tmp_path / f"holed_{name}"
    write_c3d(take.with_positions(positions), holed_path)
    holed = read_c3d(holed_path)
    result = fill(holed, method="linear")
    out = tmp_path / name
    write_c3d(holed.with_positions(result.positions), out)
    back = read_c3d(out)
    np.testing.assert_array_equal(back.generated, holed.generated | result.filled)
    assert (FILL_GROUP in fmt.parse(out).groups) == (name == "135_02.c3d")
