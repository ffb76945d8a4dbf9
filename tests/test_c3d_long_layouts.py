"""Long takes (72,000 frames x 41 markers) in every layout other tools write: each reads whole.

The corpus is generated once per session (``core.benchmarks.io.long_take_layouts``, ~47 MB a file in
tmp, never committed): this project's writer, ezc3d 1.7.2 with and without TRIAL:ACTUAL_START/END_FIELD
(with its empty ROTATION group whose 16-bit DATA_START wraps into the point data), POINT:LONG_FRAMES
alone, the count implied only by the data block size, and a ROTATION block holding data behind a
wrapped pointer."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir
from core import c3d_format as fmt
from core import fill, read_c3d, write_c3d
from core.benchmarks.io import long_take_layouts, tiled_take

N = 72_000
LAYOUTS = ["ours", "long_frames_only", "data_size_only", "rotation_wrapped", "ezc3d_trial", "ezc3d_plain"]


@pytest.fixture(scope="module")
def take():
    return tiled_take(str(data_dir("c3d41") / "135_02.c3d"), N)


@pytest.fixture(scope="module")
def layouts(take, tmp_path_factory):
    try:
        import ezc3d  # noqa: F401
        with_ezc3d = True
    except ImportError:
        with_ezc3d = False
    return long_take_layouts(take, str(tmp_path_factory.mktemp("long_layouts")), ezc3d=with_ezc3d)


@pytest.mark.parametrize("name", LAYOUTS)
def test_every_layout_reads_every_frame(take, layouts, name):
    if name not in layouts:
        pytest.skip("ezc3d is not installed")
    back = read_c3d(layouts[name])
    assert back.n_frames == N and back.labels == take.labels
    np.testing.assert_array_equal(back.missing, take.missing)
    np.testing.assert_array_equal(back.positions, take.positions)  # float32 values: exact


def test_the_ezc3d_file_has_the_wrapped_empty_rotation_pointer(layouts):
    """The case of the issue: the empty ROTATION group's pointer lands inside the point data."""
    if "ezc3d_trial" not in layouts:
        pytest.skip("ezc3d is not installed")
    c3d = fmt.parse(layouts["ezc3d_trial"])
    pointer = (int(c3d.param("ROTATION", "DATA_START").uints()[0]) - 1) * fmt.BLOCK
    assert c3d.data_offset < pointer < c3d.data_offset + N * c3d.values_per_frame * 4
    assert c3d.param("ROTATION", "USED").uints()[0] == 0 and c3d.other_blocks == ()


def test_a_wrapped_pointer_of_a_group_with_data_is_recognised(layouts):
    c3d = fmt.parse(layouts["rotation_wrapped"])
    (offset, name), = c3d.other_blocks
    stored = int(c3d.param("ROTATION", "DATA_START").uints()[0])
    assert name == "ROTATION" and offset == (stored - 1 + 65536) * fmt.BLOCK
    rotations = np.frombuffer(c3d.buffer, "<f4", N * 17, offset).reshape(N, 17)
    assert (rotations[:, [0, 5, 10, 15]] == 1).all()


def test_a_pointer_that_fits_nowhere_in_the_file_is_ignored(layouts, tmp_path):
    """A group that says it holds data but points before the point data: the pointer is not used."""
    from core.benchmarks.io import _rewrite_parameters

    out = tmp_path / "bad_pointer.c3d"

    def edit(groups):
        group = fmt.Group(max(g.id for g in groups.values()) + 1, "ODD")
        group.params["USED"] = fmt.int_param("USED", [3], scalar=True)
        group.params["DATA_START"] = fmt.int_param("DATA_START", [2], scalar=True)  # before the points
        groups["ODD"] = group
    _rewrite_parameters(layouts["ours"], str(out), edit)
    assert read_c3d(out).n_frames == N


@pytest.mark.parametrize("name", ["ezc3d_trial", "rotation_wrapped"])
def test_fill_then_write_keeps_every_frame(take, layouts, name, tmp_path):
    """fill -> write of a long take written by another tool: 72,000 frames, read back whole by this
    reader and by ezc3d; a ROTATION block behind a wrapped pointer is copied unchanged."""
    if name not in layouts:
        pytest.skip("ezc3d is not installed")
    source = read_c3d(layouts[name])
    result = fill(source, method="linear")
    assert result.filled.any()
    out = tmp_path / "filled.c3d"
    write_c3d(source.with_positions(result.positions), out)
    back = read_c3d(out)
    assert back.n_frames == N
    observed = ~source.missing
    np.testing.assert_array_equal(back.positions[observed], source.positions[observed])
    np.testing.assert_allclose(back.positions[result.filled], result.positions[result.filled], rtol=1e-6)
    np.testing.assert_array_equal(back.missing, np.isnan(result.positions).any(axis=2))
    if name == "rotation_wrapped":
        src, dst = fmt.parse(layouts[name]), fmt.parse(out)
        (src_offset, _), = src.other_blocks
        (dst_offset, _), = dst.other_blocks
        assert src.buffer[src_offset:] == dst.buffer[dst_offset:]
    if name == "rotation_wrapped":
        return  # ezc3d 1.7.2 reads at most 65,535 frames of any file with a ROTATION group
    ezc3d = pytest.importorskip("ezc3d")
    points = ezc3d.c3d(str(out))["data"]["points"]
    assert points.shape[2] == N
    xyz = np.moveaxis(points[:3], (0, 1, 2), (2, 1, 0))
    np.testing.assert_array_equal(np.isnan(xyz).any(axis=2), back.missing)
    np.testing.assert_allclose(xyz[~back.missing], back.positions[~back.missing], rtol=1e-6)
