"""The kept key masks (scene.key_cache): the gap list reads no curve after the add-on's own writes,
and a marker whose keys were added or deleted since is read again, so the masks stay true."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from .conftest import data_file


@pytest.fixture
def squat(scene, addon):
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d"))) == {'FINISHED'}
    return scene.mocap_gapfill.take


def _masks_read_from_the_curves(addon, root):
    """(keyed, generated) straight from every x curve, bypassing the kept masks."""
    return tuple(np.array(a) for a in addon.scene.take_data.key_masks(root, fresh=True))


def _no_curve_reads(addon, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a curve was read")

    monkeypatch.setattr(addon.scene.keys, "read_co", refuse)
    monkeypatch.setattr(addon.scene.keys, "read_types", refuse)


def test_gap_list_after_import_and_fill_reads_no_curve(squat, addon, monkeypatch):
    settings = bpy.context.scene.mocap_gapfill
    rows = [(g.marker, g.start, g.stop, g.status) for g in settings.gaps]
    with monkeypatch.context() as patch:
        _no_curve_reads(addon, patch)
        addon.scene.gap_list.refresh(bpy.context.scene, squat)
    assert [(g.marker, g.start, g.stop, g.status) for g in settings.gaps] == rows
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    kept = tuple(np.array(a) for a in addon.scene.take_data.key_masks(squat))
    with monkeypatch.context() as patch:
        _no_curve_reads(addon, patch)
        addon.scene.gap_list.refresh(bpy.context.scene, squat)
    assert any(g.status == 'FILLED' for g in settings.gaps)
    for got, truth in zip(kept, _masks_read_from_the_curves(addon, squat)):
        np.testing.assert_array_equal(got, truth)


def test_keys_deleted_by_hand_are_seen_without_a_full_refresh(squat, addon):
    take_data = addon.scene.take_data
    addon.scene.gap_list.refresh(bpy.context.scene, squat)
    obj = take_data.markers(squat)[5]
    curve = addon.scene.anim_compat.find_fcurve(obj, "location", 0)
    first = squat["mocap_frame_start"]
    for frame in range(first + 400, first + 410):
        curve.keyframe_points.remove(next(p for p in curve.keyframe_points if p.co[0] == frame))
    keyed, generated = take_data.key_masks(squat)
    assert not keyed[400:410, 5].any() and keyed[399, 5] and keyed[410, 5]
    for got, truth in zip((keyed, generated), _masks_read_from_the_curves(addon, squat)):
        np.testing.assert_array_equal(got, truth)


def test_the_kept_masks_are_read_only(squat, addon):
    keyed, generated = addon.scene.take_data.key_masks(squat)
    with pytest.raises(ValueError):
        keyed[0, 0] = not keyed[0, 0]
