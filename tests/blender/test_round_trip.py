"""Fill -> export -> re-import keeps the "filled" marking (issue 10 item 5)."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from .conftest import data_file

TAKES = [("real_gaps", "squat.c3d"), ("real_gaps", "Walking_Hybrid_1_1.c3d")]


@pytest.fixture
def marking(addon):
    return addon.scene.marking


@pytest.mark.parametrize("folder,name", TAKES)
def test_fill_export_reimport_gives_generated_keys_on_exactly_the_filled_samples(scene, addon, marking, tmp_path,
                                                                                 folder, name):
    ezc3d = pytest.importorskip("ezc3d")
    path = data_file(folder, name)
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    root = scene.mocap_gapfill.take
    assert bpy.ops.mocap_gapfill.fill_gaps(method='SPLINE', max_gap=0.5) == {'FINISHED'}
    take, generated = addon.scene.take_data.read(root)
    assert generated.any() and take.missing.any()  # some filled, some (long or edge gaps) still missing
    out = tmp_path / f"filled_{name}"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}

    meta = ezc3d.c3d(str(out))["data"]["meta_points"]
    residuals, masks = meta["residuals"][0].T, meta["camera_masks"]  # (frames, markers), (7, markers, frames)
    assert (residuals[generated] == 0).all()
    assert not masks.transpose(2, 1, 0)[generated].any()
    assert (residuals[take.missing] == -1).all()
    source = ezc3d.c3d(str(path))["data"]["meta_points"]["residuals"][0].T
    observed = ~generated & ~take.missing
    np.testing.assert_array_equal(residuals[observed], source[observed])  # measured samples keep theirs

    records = dict(addon.scene.take_data.fill_records(root))
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(out)) == {'FINISHED'}
    again = scene.mocap_gapfill.take
    assert again != root
    back, back_generated = addon.scene.take_data.read(again)
    np.testing.assert_array_equal(back_generated, generated)
    np.testing.assert_array_equal(back.missing, take.missing)
    # Walking_Hybrid's own residual-0 samples came in as GENERATED ("file") and go back out as such.
    # Edge gaps may be filled only next to the data (PARTIAL rows): every row with a fill has its record.
    rows = {addon.scene.take_data.gap_key(g.marker_index, g.start, g.stop): g
            for g in scene.mocap_gapfill.gaps if g.status != 'UNFILLED'}
    assert rows.keys() == records.keys()
    assert "spline" in {g.method for g in rows.values() if g.status == 'FILLED'}
    back_records = addon.scene.take_data.fill_records(again)
    for key, record in records.items():
        assert back_records[key]["method"] == record["method"]
        assert back_records[key].get("confidence", 0.0) == pytest.approx(record.get("confidence", 0.0), abs=1e-6)


def test_filled_ranges_carry_method_and_confidence(scene, addon, marking):
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d"))) == {'FINISHED'}
    root = scene.mocap_gapfill.take
    row = next(i for i, g in enumerate(scene.mocap_gapfill.gaps) if not g.edge)
    assert bpy.ops.mocap_gapfill.fill_gap(index=row, method='LINEAR') == {'FINISHED'}
    take, generated = addon.scene.take_data.read(root)
    ranges = marking.filled_ranges(root, take, generated)
    gap = scene.mocap_gapfill.gaps[row]
    assert [(r.marker, r.start, r.stop, r.method) for r in ranges] == [(gap.marker, gap.start, gap.stop, "linear")]
    assert ranges[0].confidence == pytest.approx(gap.confidence, abs=1e-6)


def test_a_files_own_calculated_sample_shows_as_filled_in_the_file(scene, addon, marking):
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("c3d41", "02_01.c3d"))) == {'FINISHED'}
    (row,) = scene.mocap_gapfill.gaps  # RWRA sample 338: residual 0 among measured samples
    assert (row.marker, row.start, row.status, row.method) == ("RWRA", 338, 'FILLED', "file")
    assert addon.ui.panels.status_text(row) == "filled in the file"


def test_export_parses_the_source_file_once(scene, addon, tmp_path, monkeypatch):
    """The source gives the exact observed values back and is the writer's template: one parse."""
    path = data_file("real_gaps", "squat.c3d")
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    fmt = addon.core.c3d_format
    real_parse, files = fmt.parse, []

    def parse(name, *args, **kwargs):
        if not args and not kwargs:  # a file on disk (the output is checked from its bytes in memory)
            files.append(str(name))
        return real_parse(name, *args, **kwargs)

    monkeypatch.setattr(fmt, "parse", parse)
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(tmp_path / "out.c3d")) == {'FINISHED'}
    assert files == [str(path)], files
