"""Issue 14 in Blender: a 10-minute take (72,000 frames x 41 markers, 120 Hz) written by ezc3d with
TRIAL:ACTUAL_START/END_FIELD and ezc3d's empty ROTATION group imports whole, fills, and exports
72,000 frames that the project's reader reads back whole.

The file is generated in tmp from a real take (tiled), with gaps before and after frame 65,535.
Until the reader fix of issue 14 (the C3D layer's branch) is merged, the import is refused with
"data block holds 20850 frames ..."; the test then reports XFAIL naming that, and fails on any
other problem."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from .conftest import data_file

pytestmark = pytest.mark.slow

FRAMES = 72_000
GAPS = ((0, 1000, 1060), (1, 1000, 1030), (2, 70_000, 70_120))  # (marker, start, stop) sample indices


@pytest.fixture(scope="module")
def ezc3d_long_take(addon, tmp_path_factory):
    ezc3d = pytest.importorskip("ezc3d")
    take = addon.core.read_c3d(str(data_file("c3d41", "02_01.c3d")))
    positions = np.tile(take.positions, (-(-FRAMES // take.n_frames), 1, 1))[:FRAMES].copy()
    for marker, start, stop in GAPS:
        positions[start:stop, marker] = np.nan
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [120.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(take.labels)
    points = np.ones((4, take.n_markers, FRAMES))
    points[:3] = positions.transpose(2, 1, 0)  # NaN: ezc3d writes the sample as missing
    c3d["data"]["points"] = points
    c3d.add_parameter("TRIAL", "ACTUAL_START_FIELD", [1, 0])
    c3d.add_parameter("TRIAL", "ACTUAL_END_FIELD", [FRAMES & 0xFFFF, FRAMES >> 16])
    path = tmp_path_factory.mktemp("long") / "long_ezc3d.c3d"
    c3d.write(str(path))
    assert "ROTATION" in c3d["parameters"], "the layout of issue 14 has ezc3d's empty ROTATION group"
    return path, positions


def test_ezc3d_long_take_imports_fills_and_exports_whole(scene, addon, ezc3d_long_take, tmp_path):
    path, positions = ezc3d_long_take
    try:
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    except RuntimeError as error:
        if "data block holds" in str(error):
            pytest.xfail(f"issue 14 reader fix not merged yet: {str(error).strip()}")
        raise
    settings = scene.mocap_gapfill
    root = settings.take
    assert root["mocap_n_frames"] == FRAMES
    assert {(g.marker_index, g.start, g.stop) for g in settings.gaps} == set(GAPS)
    assert scene.frame_end - scene.frame_start + 1 == FRAMES
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    assert all(g.status == 'FILLED' for g in settings.gaps)
    out = tmp_path / "long_filled.c3d"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}
    back = addon.core.read_c3d(str(out))
    assert back.n_frames == FRAMES and not back.missing.any()
    observed = ~np.isnan(positions[..., 0])
    np.testing.assert_allclose(back.positions[observed], positions[observed], atol=1e-3)
