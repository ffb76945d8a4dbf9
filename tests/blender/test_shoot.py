"""The shoot in Blender: the Fill panel's Prior "Other Takes in This Folder" and Pattern Fill from
Selected Markers on the gap list's selected row."""
from __future__ import annotations

import os
from types import SimpleNamespace

import bpy
import numpy as np
import pytest

from .conftest import assert_error_report, data_file, forbid_disk, select_markers
from .layout_recorder import Layout


def _poll_message(op) -> str:
    with pytest.raises(RuntimeError) as excinfo:
        op()
    return str(excinfo.value)


def _gappy_walk(addon, folder, name="walk_gap.c3d"):
    """02_01 (41 markers) with a 60-sample elbow gap, written into ``folder``; (file, original take)."""
    take = addon.core.read_c3d(str(data_file("c3d41", "02_01.c3d")))
    positions = take.positions.copy()
    positions[100:160, take.index("LELB")] = np.nan
    path = folder / name
    addon.core.write_c3d(take.with_positions(positions), str(path))
    return path, take


@pytest.fixture
def shoot_folder(tmp_path):
    """A folder of a shoot: two other takes of the 41-marker set beside the take to fill."""
    folder = tmp_path / "session"
    folder.mkdir()
    for name in ("HDM_dg_06-03_03_120.c3d", "cmu_dribble_shoot_basketball.c3d"):
        os.symlink(data_file("c3d41", name), folder / name)
    return folder


def _record_answers(addon, monkeypatch):
    answers = []
    build = addon.core.shoot.folder_prior

    def recording(take, cache, read=None, progress=None):
        answers.append((take.source_path, str(cache), build(take, cache, read, progress)))
        return answers[-1][2]

    monkeypatch.setattr(addon.core.shoot, "folder_prior", recording)
    return answers


def test_the_folder_prior_leaves_the_take_out_and_is_reused_from_the_cache(scene, addon, prior_dir, shoot_folder,
                                                                           monkeypatch):
    path, take = _gappy_walk(addon, shoot_folder)
    answers = _record_answers(addon, monkeypatch)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    root, elbow = scene.mocap_gapfill.take, take.index("LELB")
    from_file = addon.scene.take_data.read(root)[1]  # 02_01 has one sample its file calculated
    assert bpy.ops.mocap_gapfill.fill_gaps(method='DATADRIVEN', prior_source='FOLDER') == {'FINISHED'}
    first, generated = addon.scene.take_data.read(root)
    assert generated[100:160, elbow].all() and (generated & ~from_file).sum() == 60
    source, cache, answer = answers[-1]
    assert source == str(path) and not answer.cached and answer.takes == 2
    assert sorted(os.path.basename(s["path"]) for s in answer.prior.sources) == [
        "HDM_dg_06-03_03_120.c3d", "cmu_dribble_shoot_basketball.c3d"]  # the take itself left out
    others = [addon.core.read_c3d(str(shoot_folder / name))
              for name in ("HDM_dg_06-03_03_120.c3d", "cmu_dribble_shoot_basketball.c3d")]
    assert answer.prior.n_frames == addon.core.prior.build_prior(others).n_frames
    assert os.path.dirname(cache) == str(prior_dir) and os.listdir(cache)  # beside the library cache
    assert sorted(os.listdir(shoot_folder)) == sorted(["walk_gap.c3d", "HDM_dg_06-03_03_120.c3d",
                                                       "cmu_dribble_shoot_basketball.c3d"])  # nothing written there
    error_cm = np.linalg.norm(first.positions[100:160, elbow] - take.positions[100:160, elbow], axis=1).mean() / 10
    assert error_cm < 10.0, f"fill error {error_cm:.1f} cm"
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}

    def no_reading(path):
        raise AssertionError(f"{path} read again: the cache should have been reused")

    monkeypatch.setattr(addon.core.shoot, "_read_c3d", no_reading)
    assert addon.operators.fill.fill(bpy.context, method='DATADRIVEN', prior_source='FOLDER') == {'FINISHED'}
    assert answers[-1][2].cached and answers[-1][2].prior is answer.prior  # the left-out prior kept, trees and all
    again, _ = addon.scene.take_data.read(root)
    np.testing.assert_array_equal(again.positions, first.positions)
    line = addon.scene.library.folder_line(str(path))
    assert "2 other takes" in line and "cache reused" in line

    os.utime(shoot_folder / "HDM_dg_06-03_03_120.c3d", follow_symlinks=True)  # a take changed: read again
    monkeypatch.undo()
    answers = _record_answers(addon, monkeypatch)
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}
    assert bpy.ops.mocap_gapfill.fill_gaps(method='DATADRIVEN', prior_source='FOLDER') == {'FINISHED'}
    assert not answers[-1][2].cached and answers[-1][2].takes == 2


def test_a_fill_stopped_while_the_folder_is_read_fills_nothing(scene, addon, prior_dir, shoot_folder):
    path, _ = _gappy_walk(addon, shoot_folder)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    before = addon.scene.take_data.read(scene.mocap_gapfill.take)[1]
    reports = []
    result = addon.operators.fill.fill(bpy.context, method='DATADRIVEN', prior_source='FOLDER',
                                       progress=lambda done, total: False, report=lambda kind, text: reports.append(
                                           (kind, text)))
    assert result == {'CANCELLED'}
    assert reports == [({'WARNING'}, f"stopped while reading the takes in {shoot_folder}: nothing filled")]
    np.testing.assert_array_equal(addon.scene.take_data.read(scene.mocap_gapfill.take)[1], before)
    assert not any(prior_dir.rglob("folder-*"))  # nothing half-built kept


def test_a_folder_without_another_usable_take_is_reported(scene, addon, prior_dir, tmp_path):
    alone = tmp_path / "alone"
    alone.mkdir()
    path, _ = _gappy_walk(addon, alone)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    settings = scene.mocap_gapfill
    before = addon.scene.take_data.read(settings.take)[1]
    settings.prior_source = 'FOLDER'  # the panel lists the folder once
    fill_panel = addon.ui.panels.MOCAP_GAPFILL_PT_fill
    layout = Layout()
    fill_panel.draw(SimpleNamespace(layout=layout), bpy.context)
    assert any("no other C3D take in alone" in label for label in layout.labels())
    other = tmp_path / "other"
    other.mkdir()
    os.symlink(data_file("c3d41", "02_01.c3d"), other / "walk.c3d")
    os.symlink(data_file("c3d41", "85_02.c3d"), other / "jumps.c3d")
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(other / "walk.c3d"))  # the setting stays: listed at import
    layout = Layout()
    fill_panel.draw(SimpleNamespace(layout=layout), bpy.context)
    assert any("1 other C3D file in other" in label for label in layout.labels()), layout.labels()
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='DATADRIVEN')
    assert_error_report(excinfo, "prior", "no other C3D take")
    np.testing.assert_array_equal(addon.scene.take_data.read(settings.take)[1], before)  # nothing filled
    os.symlink(data_file("c3d41", "01_01.c3d"), alone / "01_01.c3d")  # 42 markers: another set
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.fill_gaps(method='DATADRIVEN')
    assert_error_report(excinfo, "marker set", "01_01.c3d: another marker set")
    assert sorted(os.listdir(alone)) == ["01_01.c3d", "walk_gap.c3d"]
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}  # a method without a prior fills


def _keys(addon, root):
    out = {}
    for obj in addon.scene.take_data.markers(root):
        for axis in range(3):
            curve = addon.scene.anim_compat.find_fcurve(obj, "location", axis)
            out[obj[addon.scene.take_data.LABEL], axis] = tuple(a.copy() for a in addon.scene.keys.read(curve))
    return out


def test_pattern_fill_from_selected_markers(squat, addon):
    settings, ops = bpy.context.scene.mocap_gapfill, bpy.ops.mocap_gapfill
    settings.gap_index = -1
    assert "Select a gap" in _poll_message(ops.pattern_fill_selected)
    index = next(i for i, g in enumerate(settings.gaps) if g.marker == "ROHAND" and g.start == 24)
    settings.gap_index = index  # selects the gap's marker only
    assert "donor" in _poll_message(ops.pattern_fill_selected)
    observed, _ = addon.scene.take_data.read(squat, include_generated=False)
    span = observed.missing[23:58]
    absent = next(label for j, label in enumerate(observed.labels)
                  if span[:, j].any() and label != "ROHAND")
    select_markers(addon, squat, ["ROHAND", absent])
    assert absent in _poll_message(ops.pattern_fill_selected)
    select_markers(addon, squat, ["ROHAND", "ROWR", "RIWR", "RWRE"])
    assert "one or two" in _poll_message(ops.pattern_fill_selected)
    before = _keys(addon, squat)
    select_markers(addon, squat, ["ROHAND", "ROWR"])
    assert ops.pattern_fill_selected.poll()
    assert ops.pattern_fill_selected() == {'FINISHED'}
    take, generated = addon.scene.take_data.read(squat)
    m = take.index("ROHAND")
    assert generated[24:57, m].all() and generated.sum() == 33  # keys only in the gap
    gap = next(g for g in addon.core.find_gaps(observed.missing) if g.marker == m and g.start == 24)
    expected = addon.core.fill(observed, [gap], method="pattern", donor_labels=("ROWR",))
    np.testing.assert_allclose(take.positions[24:57, m], expected.positions[24:57, m], atol=1e-3)
    row = settings.gaps[index]
    assert row.status == 'FILLED' and row.method == "pattern"
    observed_after, _ = addon.scene.take_data.read(squat, include_generated=False)
    np.testing.assert_array_equal(observed_after.positions, observed.positions)  # nothing observed altered
    assert ops.remove_fill() == {'FINISHED'}
    _same_keys(before, _keys(addon, squat))
    # Fill This Gap with Pattern and the selected markers as donors is the same fill.
    assert ops.fill_gap(index=index, method='PATTERN', selected_donors=True) == {'FINISHED'}
    np.testing.assert_array_equal(addon.scene.take_data.read(squat)[0].positions, take.positions)
    assert ops.remove_gap_fill(index=index) == {'FINISHED'}
    _same_keys(before, _keys(addon, squat))


def _same_keys(before, after):
    assert after.keys() == before.keys()
    for key in before:
        for old, new in zip(before[key], after[key]):
            np.testing.assert_array_equal(old, new)


def test_the_pattern_button_is_in_the_selected_gap_box_and_undoable(squat, addon):
    settings = bpy.context.scene.mocap_gapfill
    settings.gap_index = 0
    layout = Layout()
    addon.ui.panels.MOCAP_GAPFILL_PT_gaps.draw(SimpleNamespace(layout=layout), bpy.context)
    assert "mocap_gapfill.pattern_fill_selected" in layout.operators()
    rna = bpy.ops.mocap_gapfill.pattern_fill_selected.get_rna_type()
    assert rna.name == "Pattern Fill from Selected Markers"
    assert {'REGISTER', 'UNDO'} <= set(addon.operators.navigate.MOCAP_GAPFILL_OT_pattern_fill_selected.bl_options)


def test_drawing_the_folder_prior_never_touches_the_disk(scene, addon, prior_dir, shoot_folder, monkeypatch):
    path, _ = _gappy_walk(addon, shoot_folder)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    scene.mocap_gapfill.prior_source = 'FOLDER'

    forbid_disk(monkeypatch, (os, "scandir"))
    layout = Layout()
    addon.ui.panels.MOCAP_GAPFILL_PT_fill.draw(SimpleNamespace(layout=layout), bpy.context)
    assert any("2 other C3D files in session" in label for label in layout.labels()), layout.labels()
