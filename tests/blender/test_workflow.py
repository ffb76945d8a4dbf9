"""The animator's workflow (issue 10): up axis, several files at once, body parts for any marker set."""
from __future__ import annotations

import bpy
import numpy as np

from .conftest import data_file


def _import(path, **options):
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path), **options) == {'FINISHED'}
    return bpy.context.scene.mocap_gapfill.take


def _world(addon, root, frames):
    """(len(frames), markers, 3) world positions of the markers with a sample on each frame (NaN else)."""
    take, _ = addon.scene.take_data.read(root)
    start = addon.scene.take_data.frame_start(root)
    out = np.full((len(frames), take.n_markers, 3), np.nan)
    objects = addon.scene.take_data.markers(root)
    for row, frame in enumerate(frames):
        bpy.context.scene.frame_set(frame)
        for m, obj in enumerate(objects):
            if not take.missing[frame - start, m]:
                out[row, m] = obj.matrix_world.translation
    return out


def test_squat_stands_after_import(scene, addon):
    root = _import(data_file("real_gaps", "squat.c3d"))
    assert root["mocap_up_axis"] == "+Y" and root["mocap_up_cue"] == "labels"
    start = addon.scene.take_data.frame_start(root)
    world = _world(addon, root, [start + k for k in (0, 600, 1200, 1800, 2400)])
    extent = np.nanmax(world, axis=1) - np.nanmin(world, axis=1)  # per frame, metres
    assert (np.argmax(extent, axis=1) == 2).all() and (extent[:, 2] > 0.8).all()  # 0.92 m deep in the squat
    take, _ = addon.scene.take_data.read(root)
    head, toe = take.index("LFHD"), take.index("LTOE")
    assert np.nanmedian(world[:, head, 2]) > 1.4 and np.nanmedian(world[:, toe, 2]) < 0.2


def test_a_chosen_up_axis_and_z_up_takes_keep_their_frame(scene, addon):
    root = _import(data_file("c3d41", "02_01.c3d"))
    assert root["mocap_up_axis"] == "+Z"
    np.testing.assert_allclose(np.array(root.matrix_world), np.eye(4), atol=1e-7)
    tilted = _import(data_file("c3d41", "02_01.c3d"), up_axis='X')
    r = np.array(tilted.matrix_world)[:3, :3]
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 0, 1], atol=1e-6)
    assert tilted["mocap_up_cue"] == "given"


def test_export_writes_the_files_own_axes(scene, addon, tmp_path):
    path = data_file("real_gaps", "squat.c3d")
    _import(path)
    out = tmp_path / "squat_out.c3d"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}
    original, written = addon.core.read_c3d(str(path)), addon.core.read_c3d(str(out))
    np.testing.assert_array_equal(written.positions, original.positions)  # Y-up, as in the file


def test_several_files_import_as_one_collection_each(scene, addon):
    first, second = data_file("c3d41", "02_01.c3d"), data_file("real_gaps", "squat.c3d")
    assert bpy.ops.mocap_gapfill.import_c3d(directory=str(first.parent), files=[{"name": first.name}]) == {'FINISHED'}
    result = bpy.ops.mocap_gapfill.import_c3d(
        directory=str(first.parent.parent), files=[{"name": f"c3d41/{first.name}"}, {"name": f"real_gaps/{second.name}"}])
    assert result == {'FINISHED'}
    roots = addon.scene.take_data.scene_roots(scene)
    assert len(roots) == 3
    collections = {r.users_collection[0].name for r in roots}
    assert len(collections) == 3
    assert scene.mocap_gapfill.take.name.startswith("squat")


def test_a_bad_file_among_several_is_reported_and_the_rest_imported(scene, addon, tmp_path):
    bad = tmp_path / "broken.c3d"
    bad.write_bytes(b"not a c3d file")
    good = data_file("c3d41", "02_01.c3d")
    (tmp_path / good.name).symlink_to(good)
    assert bpy.ops.mocap_gapfill.import_c3d(directory=str(tmp_path),
                                            files=[{"name": bad.name}, {"name": good.name}]) == {'FINISHED'}
    assert len(addon.scene.take_data.scene_roots(scene)) == 1


def delete_keys(addon, root, label, first, last):
    """Delete a marker's location keys on frames first..last by script (as a hand edit would)."""
    obj = next(o for o in addon.scene.take_data.markers(root) if o[addon.scene.take_data.LABEL] == label)
    for axis in range(3):
        points = addon.scene.anim_compat.find_fcurve(obj, "location", axis).keyframe_points
        for point in reversed([p for p in points if first <= p.co[0] <= last]):
            points.remove(point)


def test_a_plug_in_gait_take_gets_body_parts(scene, addon):
    root = _import(data_file("other_sets", "plugin_gait_fullbody", "PiG_Motion-FlatFoot-Full.c3d"))
    start = addon.scene.take_data.frame_start(root)
    expected = {"LASI": "pelvis", "RPSI": "pelvis", "LTIB": "left_leg", "RTOE": "right_leg", "RBAK": "torso",
                "LWRA": "left_arm", "RFHD": "head"}
    for label in expected:
        delete_keys(addon, root, label, start + 100, start + 109)
    assert bpy.ops.mocap_gapfill.refresh_gaps() == {'FINISHED'}
    rows = {g.marker: g.body_part for g in scene.mocap_gapfill.gaps if g.start == 100 and g.stop == 110}
    assert rows == expected


def test_squat_gap_rows_have_body_parts(scene, addon):
    _import(data_file("real_gaps", "squat.c3d"))
    gaps = scene.mocap_gapfill.gaps
    assert len(gaps) == 147 and sum(g.body_part == "other" for g in gaps) == 0


def test_learned_segments_appear_in_the_body_part_filter(scene, addon):
    _import(data_file("real_gaps", "squat.c3d"))
    gaps = scene.mocap_gapfill.gaps
    gaps[0].body_part, gaps[1].body_part = "segment_2", "segment_10"  # as core.segments would name them
    properties = addon.ui.properties
    ids = [item[0] for item in properties._part_items_of(None, bpy.context)]
    assert ids[:len(properties.PARTS)] == [p[0] for p in properties.PARTS]
    assert ids[len(properties.PARTS):] == ["segment_2", "segment_10"]
    assert addon.core.body_parts.PARTS[-1] == "other"
