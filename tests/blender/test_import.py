"""Import real takes: keys on exactly the observed samples, positions in metres, scene set, gaps as core."""
from __future__ import annotations

import os

import bpy
import numpy as np
import pytest

from .conftest import data_file

TAKES = [("real_gaps", "squat.c3d"), ("c3d41", "02_01.c3d"), ("c3d41", "HDM_dg_06-03_03_120.c3d")]


def _import(path, **options):
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path), **options) == {'FINISHED'}
    return bpy.context.scene.mocap_gapfill.take


@pytest.mark.parametrize("folder,name", TAKES)
def test_keys_are_the_observed_samples_in_metres(scene, addon, folder, name):
    path = data_file(folder, name)
    take = addon.core.read_c3d(str(path))
    root = _import(path)
    td = addon.scene.take_data
    assert td.labels(root) == take.labels
    objects = td.markers(root)
    assert [o.name for o in objects] == take.labels or len({o.name for o in objects}) == len(objects)
    observed = ~take.missing
    frames = take.first_frame + np.arange(take.n_frames)
    for m, obj in enumerate(objects):
        assert obj.parent == root and obj.users_collection[0] == root.users_collection[0]
        for axis in range(3):
            curve = addon.scene.anim_compat.find_fcurve(obj, "location", axis)
            co = addon.scene.keys.read_co(curve)
            assert len(co) == observed[:, m].sum(), f"{take.labels[m]}: keys != observed samples"
            np.testing.assert_array_equal(co[:, 0], frames[observed[:, m]])
            # Blender stores key values as float32: metres to ~1e-7 relative.
            np.testing.assert_allclose(co[:, 1], take.positions[observed[:, m], m, axis] / 1000.0, rtol=1e-6, atol=1e-7)
            interpolation = np.empty(len(co), np.uint8)
            curve.keyframe_points.foreach_get("interpolation", interpolation)
            assert (interpolation == addon.scene.anim_compat.LINEAR).all()


def test_scene_rate_and_range_follow_the_take(scene, addon):
    path = data_file("real_gaps", "squat.c3d")
    take = addon.core.read_c3d(str(path))
    root = _import(path)
    assert scene.render.fps / scene.render.fps_base == pytest.approx(take.rate)
    assert scene.frame_start == take.first_frame
    assert scene.frame_end == take.first_frame + take.n_frames - 1
    assert root["mocap_rate"] == take.rate and root["mocap_units"] == take.units
    assert os.path.samefile(root["mocap_source"], path)  # the source file, however the path is spelled
    assert list(root["mocap_labels"]) == take.labels


def test_options_scale_start_frame_and_keep_scene(scene, addon):
    path = data_file("c3d41", "02_01.c3d")
    take = addon.core.read_c3d(str(path))
    scene.render.fps = 24
    root = _import(path, scale=2.0, use_file_frames=False, start_frame=101, set_scene=False)
    assert scene.render.fps == 24 and scene.frame_start == 1
    obj = addon.scene.take_data.markers(root)[0]
    co = addon.scene.keys.read_co(addon.scene.anim_compat.find_fcurve(obj, "location", 2))
    first = np.flatnonzero(~take.missing[:, 0])[0]
    assert co[0, 0] == 101 + first
    assert co[0, 1] == pytest.approx(take.positions[first, 0, 2] * 0.002, rel=1e-6)
    # The take read back from the keys is the file, whatever the scale and start frame.
    back, generated = addon.scene.take_data.read(root)
    np.testing.assert_array_equal(generated, take.generated)  # RWRA 338: residual 0 in the file, "calculated"
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(take.positions))
    np.testing.assert_allclose(back.positions, take.positions, atol=1e-3, equal_nan=True)


def test_gap_list_from_keys_equals_core_gaps(scene, addon):
    path = data_file("real_gaps", "squat.c3d")
    take = addon.core.read_c3d(str(path))
    _import(path)
    expected = [(take.labels[g.marker], g.start, g.stop) for g in addon.core.find_gaps(take.missing)]
    assert expected, "squat.c3d has real gaps"
    items = scene.mocap_gapfill.gaps
    assert [(i.marker, i.start, i.stop) for i in items] == expected
    assert all(i.status == 'UNFILLED' for i in items)
    item = items[0]
    assert item.frame_start == take.first_frame + item.start and item.frame_end == take.first_frame + item.stop - 1
    assert item.seconds == pytest.approx((item.stop - item.start) / take.rate)
    assert scene.mocap_gapfill.missing_percent == pytest.approx(100 * take.missing.mean(), abs=1e-4)


def test_missing_samples_show_the_marker_as_missing(scene, addon):
    path = data_file("real_gaps", "squat.c3d")
    root = _import(path)
    item = scene.mocap_gapfill.gaps[0]
    obj = addon.scene.take_data.markers(root)[item.marker_index]
    size = root["mocap_marker_size"]
    inside = (item.frame_start + item.frame_end) // 2
    scene.frame_set(inside)
    assert obj.empty_display_size <= 1e-4  # Blender's minimum: an invisible point
    scene.frame_set(item.frame_end + 1 if item.stop < root["mocap_n_frames"] else item.frame_start - 1)
    assert obj.empty_display_size == pytest.approx(size)


def test_selecting_a_gap_selects_the_marker_and_moves_the_playhead(scene, addon):
    root = _import(data_file("real_gaps", "squat.c3d"))
    settings = scene.mocap_gapfill
    index = len(settings.gaps) // 2
    settings.gap_index = index
    item = settings.gaps[index]
    obj = addon.scene.take_data.markers(root)[item.marker_index]
    assert scene.frame_current == item.frame_start
    assert bpy.context.view_layer.objects.active == obj and obj.select_get()
    assert [o for o in bpy.context.selected_objects] == [obj]
