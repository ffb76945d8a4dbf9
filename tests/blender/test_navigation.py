"""Navigation, per-row actions, the overlay and the self-refreshing gap list (issue 10, items 2-4, 7)."""
from __future__ import annotations

import os
import sys

import bpy
import numpy as np
import pytest

from .conftest import select_markers


def test_jump_to_gap_lands_on_the_first_gaps_start(squat, addon):
    scene, root = bpy.context.scene, squat
    select_markers(addon, root, [])
    bpy.context.view_layer.objects.active = root
    first = min(g.frame_start for g in scene.mocap_gapfill.gaps)
    scene.frame_set(scene.frame_start - 1)
    assert bpy.ops.mocap_gapfill.jump_to_gap(direction='NEXT') == {'FINISHED'}
    assert scene.frame_current == first
    active = scene.mocap_gapfill.gaps[scene.mocap_gapfill.gap_index]
    assert active.frame_start == first
    assert not any(o.select_get() for o in addon.scene.take_data.markers(root))  # the selection is kept
    second = min(g.frame_start for g in scene.mocap_gapfill.gaps if g.frame_start > first)
    assert bpy.ops.mocap_gapfill.jump_to_gap(direction='NEXT') == {'FINISHED'}
    assert scene.frame_current == second
    assert bpy.ops.mocap_gapfill.jump_to_gap(direction='PREVIOUS') == {'FINISHED'}
    assert scene.frame_current == first


def test_jump_to_gap_follows_the_selected_markers_and_skips_filled_gaps(squat, addon):
    scene, root = bpy.context.scene, squat
    rows = scene.mocap_gapfill.gaps
    label = "ROHAND"  # gaps at samples 24-56, 61, 200 ...
    own = sorted(g.frame_start for g in rows if g.marker == label)
    select_markers(addon, root, [label])
    scene.frame_set(scene.frame_start - 1)
    assert bpy.ops.mocap_gapfill.jump_to_gap() == {'FINISHED'}
    assert scene.frame_current == own[0]
    index = next(i for i, g in enumerate(rows) if g.marker == label and g.frame_start == own[0])
    assert bpy.ops.mocap_gapfill.fill_gap(index=index, method='LINEAR') == {'FINISHED'}
    assert next(g for g in rows if g.marker == label and g.frame_start == own[0]).status == 'FILLED'
    scene.frame_set(scene.frame_start - 1)
    assert bpy.ops.mocap_gapfill.jump_to_gap() == {'FINISHED'}
    assert scene.frame_current == own[1]  # the filled first gap is skipped
    scene.frame_set(scene.frame_start - 1)
    assert bpy.ops.mocap_gapfill.jump_to_gap(unfilled_only=False) == {'FINISHED'}
    assert scene.frame_current == own[0]
    scene.frame_set(own[-1])
    before = settings.gap_index if (settings := scene.mocap_gapfill) else None
    assert bpy.ops.mocap_gapfill.jump_to_gap(direction='NEXT') == {'FINISHED'}  # says "no further gap"
    assert scene.frame_current == own[-1] and settings.gap_index == before


def test_per_row_fill_fills_exactly_one_gap(squat, addon):
    scene, root = bpy.context.scene, squat
    rows = scene.mocap_gapfill.gaps
    index = next(i for i, g in enumerate(rows) if not g.edge and g.stop - g.start >= 5)
    marker, start, stop = rows[index].marker, rows[index].start, rows[index].stop
    before, _ = addon.scene.take_data.read(root)
    assert bpy.ops.mocap_gapfill.fill_gap(index=index, method='SPLINE') == {'FINISHED'}
    after, generated = addon.scene.take_data.read(root)
    m = after.index(marker)
    expected = np.zeros_like(generated)
    expected[start:stop, m] = True
    np.testing.assert_array_equal(generated, expected)
    row = next(g for g in scene.mocap_gapfill.gaps if g.marker == marker and g.start == start)
    assert row.status == 'FILLED' and row.method == "spline"
    index = next(i for i, g in enumerate(scene.mocap_gapfill.gaps) if g.marker == marker and g.start == start)
    assert bpy.ops.mocap_gapfill.remove_gap_fill(index=index) == {'FINISHED'}
    again, generated = addon.scene.take_data.read(root)
    assert not generated.any()
    np.testing.assert_array_equal(np.isnan(again.positions), np.isnan(before.positions))


def test_rigid_body_from_the_selected_markers(squat, addon):
    scene, root = bpy.context.scene, squat
    rows = scene.mocap_gapfill.gaps
    index = next(i for i, g in enumerate(rows) if g.marker == "ROHAND" and g.start == 24)
    select_markers(addon, root, ["ROHAND", "ROWR"])
    with pytest.raises(RuntimeError, match="at least 3 donor"):
        bpy.ops.mocap_gapfill.fill_gap(index=index, method='RIGID', selected_donors=True)
    donors = ["ROWR", "RIWR", "RWRE", "RIHAND"]
    select_markers(addon, root, ["ROHAND", *donors])
    assert bpy.ops.mocap_gapfill.fill_gap(index=index, method='RIGID', selected_donors=True) == {'FINISHED'}
    take, generated = addon.scene.take_data.read(root)
    m = take.index("ROHAND")
    assert generated[24:57, m].all() and generated.sum() == 33
    # The same fill as core's rigid method with these donors.
    observed, _ = addon.scene.take_data.read(root, include_generated=False)
    gap = next(g for g in addon.core.find_gaps(observed.missing) if g.marker == m and g.start == 24)
    expected = addon.core.fill(observed, [gap], method="rigid", donor_labels=sorted(donors))
    np.testing.assert_allclose(take.positions[24:57, m], expected.positions[24:57, m], atol=1e-3)
    with pytest.raises(RuntimeError, match="Rigid Body and Pattern only"):
        bpy.ops.mocap_gapfill.fill_gap(index=index, method='LINEAR', selected_donors=True)


def test_keys_collide_with_no_default_blender_key(addon):
    folder = os.path.join(bpy.utils.resource_path('LOCAL'), "scripts", "presets", "keyconfig", "keymap_data")
    sys.path.insert(0, folder)
    try:
        import blender_default
    finally:
        sys.path.remove(folder)
    items = [(args, name) for name, km_args, content in blender_default.generate_keymaps(blender_default.Params())
             if not km_args.get("modal")  # modal maps act only inside their running operator
             for _idname, args, _props in content.get("items", []) if isinstance(args, dict) and args.get("type")]
    assert len(items) > 1000  # the default key map was really read

    def collisions(key, ctrl, shift, alt):
        return [name for args, name in items if args["type"] == key and (args.get("any") or (
            bool(args.get("ctrl")), bool(args.get("shift")), bool(args.get("alt")), bool(args.get("oskey")))
            == (ctrl, shift, alt, False))]

    assert "Frames" in collisions("RIGHT_ARROW", False, True, False)  # the check sees Shift+Right (frame jump)
    keymap = addon.ui.keymap
    for key, ctrl, shift, alt, _direction, _unfilled in keymap.KEYS:
        assert collisions(key, ctrl, shift, alt) == [], key
    assert {name for name, _ in keymap.KEYMAPS} == {"3D View", "Graph Editor", "Dopesheet"}


def test_gaps_panel_is_in_the_graph_editor_too(addon):
    panel = bpy.types.MOCAP_GAPFILL_PT_gaps_graph
    assert panel.bl_space_type == 'GRAPH_EDITOR' and panel.bl_region_type == 'UI'


def test_overlay_colours_per_sample_after_a_fill(squat, addon):
    scene, root = bpy.context.scene, squat
    assert bpy.ops.mocap_gapfill.fill_gaps(method='SPLINE') == {'FINISHED'}
    take, generated = addon.scene.take_data.read(root)
    label = "ROHAND"
    m = take.index(label)
    row = next(g for g in scene.mocap_gapfill.gaps if g.marker == label and g.status == 'FILLED')
    select_markers(addon, root, [label])
    start = addon.scene.take_data.frame_start(root)
    scene.frame_set(start + (row.start + row.stop) // 2)
    scene.mocap_gapfill.overlay_window = 200
    shape = addon.ui.overlay.geometry(bpy.context)
    core_overlay = sys.modules[addon.__name__ + ".core.overlay"]
    confidence = float(row.confidence)
    style = core_overlay.OverlayStyle()
    spline = core_overlay.METHOD_COLOURS["spline"]
    centre = scene.frame_current - start
    for sample in range(max(0, centre - 200), min(take.n_frames, centre + 201)):
        hits = np.nonzero(shape.point_samples == sample)[0]
        if take.missing[sample, m]:
            assert len(hits) == 0 or np.allclose(shape.point_colours[hits[0]], style.gap)
            continue
        colour = shape.point_colours[hits[0]]
        if generated[sample, m]:
            if confidence < style.low_confidence:
                np.testing.assert_allclose(colour, style.low_confidence_colour, atol=1e-6)
            else:
                np.testing.assert_allclose(colour[:3], spline, atol=1e-6)
        else:
            np.testing.assert_allclose(colour, style.observed, atol=1e-6)
    # World coordinates: the root's rotation (Y-up file) is applied, so the track stands on Z.
    world = np.array(root.matrix_world)
    local = take.positions[row.start, m] * addon.scene.take_data.unit(root)
    hit = np.nonzero(shape.point_samples == row.start)[0][0]
    np.testing.assert_allclose(shape.points[hit], world[:3, :3] @ local + world[:3, 3], atol=1e-5)


def test_overlay_handler_is_added_and_removed_with_the_add_on(addon):
    import addon_utils

    assert addon.ui.overlay._handle is not None
    addon_utils.disable(addon.__name__, default_set=True)
    try:
        assert addon.ui.overlay._handle is None
        assert addon.ui.list_watch.on_depsgraph_update not in bpy.app.handlers.depsgraph_update_post
    finally:
        addon_utils.enable(addon.__name__, default_set=True)
    assert addon.ui.overlay._handle is not None


def test_list_refreshes_after_a_scripted_key_deletion(squat, addon):
    scene, root = bpy.context.scene, squat
    before = len(scene.mocap_gapfill.gaps)
    obj = next(o for o in addon.scene.take_data.markers(root) if o[addon.scene.take_data.LABEL] == "C7")
    start = addon.scene.take_data.frame_start(root)
    assert not any(g.marker == "C7" and g.start == 500 for g in scene.mocap_gapfill.gaps)
    for axis in range(3):
        points = addon.scene.anim_compat.find_fcurve(obj, "location", axis).keyframe_points
        for point in reversed([p for p in points if start + 500 <= p.co[0] <= start + 519]):
            points.remove(point)
    bpy.context.view_layer.update()
    rows = scene.mocap_gapfill.gaps
    assert len(rows) == before + 1
    assert any(g.marker == "C7" and g.start == 500 and g.stop == 520 for g in rows)


def test_list_stays_true_after_undo_of_a_fill(squat, addon):
    # Background Blender cannot run ed.undo; an undo swaps the keys behind the list's back, as here.
    scene, root = bpy.context.scene, squat
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    assert sum(g.status == 'FILLED' for g in scene.mocap_gapfill.gaps) > 100
    td = addon.scene.take_data
    n = td.n_frames(root)
    for m, obj in enumerate(td.markers(root)):
        td.rewrite(root, m, np.ones(n, dtype=bool), obj=obj)  # every GENERATED key gone, list untouched
    assert sum(g.status == 'FILLED' for g in scene.mocap_gapfill.gaps) > 100  # stale
    addon.ui.list_watch.on_undo_redo(scene)
    assert sum(g.status != 'UNFILLED' for g in scene.mocap_gapfill.gaps) == 0


def test_overlay_draw_hands_the_arrays_to_the_gpu(squat, addon, monkeypatch):
    """Background Blender has no GPU: a recording stand-in for ``gpu`` checks what draw() sends."""
    import types

    calls = []

    class Shader:
        def __init__(self, name):
            self.name = name

        def uniform_float(self, name, value):
            calls.append(("uniform", self.name, name))

    class Batch:
        def __init__(self, shader, kind, content):
            self.args = (shader.name, kind, {k: np.asarray(v).shape for k, v in content.items()})

        def draw(self, shader):
            calls.append(("draw",) + self.args)

    fake_gpu = types.SimpleNamespace(
        shader=types.SimpleNamespace(from_builtin=lambda name: Shader(name)),
        state=types.SimpleNamespace(blend_set=lambda mode: calls.append(("blend", mode)),
                                    point_size_set=lambda size: None, viewport_get=lambda: (0, 0, 800, 600)))
    batch_module = types.ModuleType("gpu_extras.batch")
    batch_module.batch_for_shader = Batch
    extras = types.ModuleType("gpu_extras")
    extras.batch = batch_module
    monkeypatch.setitem(sys.modules, "gpu", fake_gpu)
    monkeypatch.setitem(sys.modules, "gpu_extras", extras)
    monkeypatch.setitem(sys.modules, "gpu_extras.batch", batch_module)
    scene = bpy.context.scene
    select_markers(addon, squat, ["ROHAND"])
    scene.frame_set(addon.scene.take_data.frame_start(squat) + 40)
    addon.ui.overlay.draw()
    assert calls == []  # Show Fills is off
    scene.mocap_gapfill.show_overlay = True
    addon.ui.overlay.draw()
    shape = addon.ui.overlay.geometry(bpy.context)
    draws = [c for c in calls if c[0] == "draw"]
    assert draws == [("draw", "POLYLINE_SMOOTH_COLOR", 'LINES', {"pos": shape.lines.shape, "color": shape.line_colours.shape}),
                     ("draw", "POINT_FLAT_COLOR", 'POINTS', {"pos": shape.points.shape, "color": shape.point_colours.shape})]
    assert calls[0] == ("blend", 'ALPHA') and calls[-1] == ("blend", 'NONE')
