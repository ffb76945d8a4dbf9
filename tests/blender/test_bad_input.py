"""Bad input through the operators ends in one error report (bpy.ops raises it as RuntimeError), never
a Python exception escaping, and leaves the scene unchanged."""
from __future__ import annotations

import os
import shutil

import bpy
import pytest

from .conftest import assert_error_report, data_file


def _import_error(path):
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    assert len(bpy.data.objects) == n, "a failed import must not leave objects behind"
    return excinfo


def test_truncated_c3d(scene, tmp_path):
    source = data_file("c3d41", "02_01.c3d")
    broken = tmp_path / "truncated.c3d"
    broken.write_bytes(source.read_bytes()[: os.path.getsize(source) // 3])
    assert_error_report(_import_error(broken), "truncated.c3d")


def test_not_a_c3d_file(scene, tmp_path):
    text = tmp_path / "notes.c3d"
    text.write_text("this is not motion capture data\n" * 50)
    assert_error_report(_import_error(text), "notes.c3d")


def test_missing_file(scene, tmp_path):
    assert_error_report(_import_error(tmp_path / "nowhere.c3d"), "nowhere.c3d")


@pytest.mark.parametrize("name", ["badParameterOffset.c3d", "parameterOverflow.c3d"])
def test_odd_files_load_or_are_refused_cleanly(scene, name):
    path = data_file("formats", "btk", name)
    try:
        result = bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    except RuntimeError as error:
        assert "Traceback" not in str(error) and name in str(error), str(error)
    else:
        assert result == {'FINISHED'}


def test_unknown_marker_set_for_the_prior(scene, addon, prior_dir, tmp_path):
    """A library prior of the 41-marker set does not fit a take of another marker set: it is named in
    a warning and the take's own frames fill it (issue 10 item 6), not an error."""
    library = tmp_path / "library"
    library.mkdir()
    for name in ("02_01.c3d", "HDM_dg_06-03_03_120.c3d"):
        os.symlink(data_file("c3d41", name), library / name)
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    prefs.library_folders.clear()
    prefs.library_folders.add().path = str(library)
    assert bpy.ops.mocap_gapfill.build_prior() == {'FINISHED'}
    summary = addon.scene.library.summary()  # kept after the build: panels draw it without reading the disk
    assert "2 takes" in summary and "41 markers" in summary, summary
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    root = scene.mocap_gapfill.take
    method = next(m for m in ('DATADRIVEN', 'AUTO') if m.lower() in addon.core.METHODS)
    gap = next(i for i, g in enumerate(scene.mocap_gapfill.gaps) if not g.edge)
    scene.mocap_gapfill.gap_index = gap
    assert bpy.ops.mocap_gapfill.fill_gaps(method=method, prior_source='LIBRARY', scope='SELECTED_GAP') == {'FINISHED'}
    assert scene.mocap_gapfill.gaps[gap].status == 'FILLED'
    assert addon.scene.take_data.key_masks(root)[1].sum() > 0
    notes = []
    take, _ = addon.scene.take_data.read(root, include_generated=False)
    assert addon.operators.prior.prior_for_fill(bpy.context, take, 'LIBRARY', method.lower(), notes) is None
    assert len(notes) == 1 and "squat.c3d" in notes[0] and "marker set" in notes[0] and "41 markers" in notes[0]
    with pytest.raises(addon.core.MarkerSetError):
        addon.operators.prior.prior_for_fill(bpy.context, take, 'LIBRARY', method.lower())


def test_library_prior_not_built(scene, addon, prior_dir):
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='AUTO', prior_source='LIBRARY')
    assert_error_report(excinfo, "no library prior")


def test_build_prior_without_folders(scene, addon, prior_dir):
    bpy.context.preferences.addons[addon.__name__].preferences.library_folders.clear()
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.build_prior()
    assert_error_report(excinfo, "library folder")


def test_deleted_marker_object(scene, addon, tmp_path):
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    root = scene.mocap_gapfill.take
    bpy.data.objects.remove(addon.scene.take_data.markers(root)[3])
    bpy.context.view_layer.objects.active = root
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    assert_error_report(excinfo, "deleted")
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.export_c3d(filepath=str(tmp_path / "never_written.c3d"))
    assert_error_report(excinfo, "deleted")
    assert not (tmp_path / "never_written.c3d").exists()


def test_export_without_its_source_file(scene, addon, tmp_path):
    copy = tmp_path / "copy.c3d"
    shutil.copy(data_file("c3d41", "02_01.c3d"), copy)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(copy))
    copy.unlink()
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.export_c3d(filepath=str(tmp_path / "out.c3d"))
    assert_error_report(excinfo, "source file")
    assert not (tmp_path / "out.c3d").exists()


def test_selected_gap_scope_without_a_selection(scene):
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    scene.mocap_gapfill.is_refreshing = True
    scene.mocap_gapfill.gap_index = -1
    scene.mocap_gapfill.is_refreshing = False
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR', scope='SELECTED_GAP')
    assert_error_report(excinfo, "no gap selected")


def test_prior_cache_location(addon, monkeypatch, tmp_path):
    """Not running as an extension (tests, legacy add-on): the cache goes to Blender's user config
    folder, never into the add-on folder; MOCAP_GAPFILL_PRIOR_DIR overrides it."""
    prior = addon.scene.library
    monkeypatch.delenv("MOCAP_GAPFILL_PRIOR_DIR", raising=False)
    monkeypatch.setenv("BLENDER_USER_CONFIG", str(tmp_path / "config"))
    path = prior.cache_path()
    assert path == str(tmp_path / "config" / "mocap_gapfill" / "prior" / "library.npz")
    assert os.path.isdir(os.path.dirname(path))
    assert not path.startswith(os.path.dirname(os.path.dirname(prior.__file__)))
    monkeypatch.setenv("MOCAP_GAPFILL_PRIOR_DIR", str(tmp_path / "override"))
    assert prior.cache_path() == str(tmp_path / "override" / "library.npz")


def test_an_unexpected_error_is_one_report(scene, addon, monkeypatch):
    """A bug inside an operator ends as a one-line error report, not a traceback in the UI."""
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))

    def broken(*args, **kwargs):
        raise ZeroDivisionError("simulated bug")

    monkeypatch.setattr(addon.operators.fill, "write_result", broken)
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    assert_error_report(excinfo, "Fill Gaps failed: simulated bug")


@pytest.mark.parametrize("operator", ["select_gap", "fill_gap", "remove_gap_fill"])
def test_a_row_past_the_gap_list_is_one_error_line(scene, operator):
    """The operators on one row of the gap list share one check: a row that is not there is one
    error line naming it, and nothing changes."""
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    if operator == "remove_gap_fill":  # greyed out until something is filled
        bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    rows = len(scene.mocap_gapfill.gaps)
    frame = scene.frame_current
    with pytest.raises(RuntimeError) as excinfo:
        getattr(bpy.ops.mocap_gapfill, operator)(index=rows + 5)
    assert_error_report(excinfo, "no gap row selected")
    assert len(scene.mocap_gapfill.gaps) == rows and scene.frame_current == frame
