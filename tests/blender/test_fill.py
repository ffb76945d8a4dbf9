"""Fill, remove fill and export through the operators on a real take with real gaps."""
from __future__ import annotations

import dataclasses
import os

import bpy
import numpy as np
import pytest

from .conftest import assert_error_report, data_file


def _snapshot(addon, root):
    """Every key of every marker: {(label, axis): (co, type)}."""
    out = {}
    for obj in addon.scene.take_data.markers(root):
        for axis in range(3):
            co, kind, interpolation = addon.scene.keys.read(addon.scene.anim_compat.find_fcurve(obj, "location", axis))
            out[obj[addon.scene.take_data.LABEL], axis] = (co.copy(), kind.copy(), interpolation.copy())
    return out


@pytest.fixture
def squat(scene, addon):
    path = data_file("real_gaps", "squat.c3d")
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    return path, scene.mocap_gapfill.take


def test_method_menu_lists_only_registered_methods(addon):
    options = addon.scene.options
    ids = [item[0] for item in options.METHOD_ITEMS]
    registered = set(addon.core.METHODS)
    assert ids == [name.upper() for name, _, _ in options.METHOD_ORDER if name in registered]
    enum = bpy.ops.mocap_gapfill.fill_gaps.get_rna_type().properties["method"].enum_items
    assert [item.identifier for item in enum] == ids  # a static enum: the same items every time
    assert 'LINEAR' in ids and 'SPLINE' in ids


def test_fill_keys_exactly_the_filled_samples(squat, addon):
    path, root = squat
    before = _snapshot(addon, root)
    take, _ = addon.scene.take_data.read(root)
    assert bpy.ops.mocap_gapfill.fill_gaps(method='SPLINE') == {'FINISHED'}
    expected = addon.core.fill(take, method="spline")
    after_take, generated = addon.scene.take_data.read(root)
    np.testing.assert_array_equal(generated, expected.filled)
    # Filled values as GENERATED keys (float32 metres), observed keys bit-identical.
    np.testing.assert_allclose(after_take.positions[expected.filled], expected.positions[expected.filled], atol=1e-3)
    fill_type = addon.scene.anim_compat.FILL_KEY
    for obj in addon.scene.take_data.markers(root):
        label = obj[addon.scene.take_data.LABEL]
        for axis in range(3):
            co, kind, _ = addon.scene.keys.read(addon.scene.anim_compat.find_fcurve(obj, "location", axis))
            old_co, old_kind, _ = before[label, axis]
            assert np.all(np.diff(co[:, 0]) > 0), "keys must stay sorted"
            keep = kind != fill_type
            np.testing.assert_array_equal(co[keep], old_co)
            np.testing.assert_array_equal(kind[keep], old_kind)
    # The panel's list: filled gaps with method and confidence; the edge gap unfilled.
    items = bpy.context.scene.mocap_gapfill.gaps
    filled = [i for i in items if i.status == 'FILLED']
    assert len(filled) >= expected.n_filled_gaps and all(i.method == "spline" for i in filled)
    assert all(0.0 < i.confidence <= 1.0 for i in filled)
    # A gap core.fill filled only in part (the rest would break the segment's distances) has keys,
    # so the list shows it as filled; only gaps without any filled sample are unfilled.
    untouched = [r for r in expected.unfilled
                 if not expected.filled[r.start:r.stop, take.labels.index(r.marker)].any()]
    assert {(i.marker, i.start) for i in items if i.status == 'UNFILLED'} == {(r.marker, r.start) for r in untouched}
    assert root["mocap_last_fill"]["samples"] == int(expected.filled.sum())


def test_filled_marker_is_visible_in_the_gap(squat, addon):
    _, root = squat
    scene = bpy.context.scene
    item = next(i for i in scene.mocap_gapfill.gaps if not i.edge and i.stop - i.start > 2)
    obj = addon.scene.take_data.markers(root)[item.marker_index]
    scene.frame_set(item.frame_start + 1)
    assert obj.empty_display_size <= 1e-4
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    scene.frame_set(item.frame_start)  # frame_set to another frame and back: the depsgraph re-evaluates
    scene.frame_set(item.frame_start + 1)
    assert obj.empty_display_size == pytest.approx(root["mocap_marker_size"])


def test_remove_fill_restores_the_exact_keys(squat, addon):
    _, root = squat
    before = _snapshot(addon, root)
    gaps_before = [(i.marker, i.start, i.stop, i.status) for i in bpy.context.scene.mocap_gapfill.gaps]
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    assert bpy.ops.mocap_gapfill.remove_fill(scope='ALL') == {'FINISHED'}
    after = _snapshot(addon, root)
    assert after.keys() == before.keys()
    for key in before:
        for a, b in zip(after[key], before[key]):
            np.testing.assert_array_equal(a, b)
    assert [(i.marker, i.start, i.stop, i.status) for i in bpy.context.scene.mocap_gapfill.gaps] == gaps_before
    assert addon.scene.take_data.fill_records(root) == {}


def test_selected_gap_and_selected_markers_scopes(squat, addon):
    _, root = squat
    scene = bpy.context.scene
    settings = scene.mocap_gapfill
    index = next(k for k, i in enumerate(settings.gaps) if not i.edge)
    settings.gap_index = index
    chosen = (settings.gaps[index].marker, settings.gaps[index].start)
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR', scope='SELECTED_GAP')
    assert [(i.marker, i.start) for i in settings.gaps if i.status == 'FILLED'] == [chosen]
    # Selected markers: every gap of the selected marker (selecting a gap selected its marker).
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR', scope='SELECTED_MARKERS')
    statuses = {i.status for i in settings.gaps if i.marker == chosen[0] and not i.edge}
    assert statuses == {'FILLED'}
    assert any(i.status == 'UNFILLED' and i.marker != chosen[0] for i in settings.gaps)
    # Remove just the selected gap's fill.
    settings.gap_index = next(k for k, i in enumerate(settings.gaps) if (i.marker, i.start) == chosen)
    bpy.ops.mocap_gapfill.remove_fill(scope='SELECTED_GAP')
    item = next(i for i in settings.gaps if (i.marker, i.start) == chosen)
    assert item.status == 'UNFILLED'


def test_max_gap_leaves_long_gaps_with_a_reason(squat, addon):
    _, root = squat
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR', max_gap=0.05)
    items = bpy.context.scene.mocap_gapfill.gaps
    rate = root["mocap_rate"]
    longer = [i for i in items if i.stop - i.start > 0.05 * rate]
    assert longer and all(i.status == 'UNFILLED' for i in longer)
    assert any(i.status == 'FILLED' for i in items)
    assert root["mocap_last_fill"]["not_filled"] >= len(longer)


def test_export_keeps_observed_samples_and_writes_fills(squat, addon, tmp_path):
    import ezc3d

    path, root = squat
    take = addon.core.read_c3d(str(path))
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    out = tmp_path / "squat_filled.c3d"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}
    original, written = ezc3d.c3d(str(path)), ezc3d.c3d(str(out))
    labels_in = original["parameters"]["POINT"]["LABELS"]["value"]
    labels_out = written["parameters"]["POINT"]["LABELS"]["value"]
    assert labels_out[:len(labels_in)] == labels_in
    a = original["data"]["points"][:3]
    b = written["data"]["points"][:3, :a.shape[1]]
    observed = ~take.missing.T  # (markers, frames) in the file's label order == take order
    for axis in range(3):
        # Unedited observed samples are written back bit-identically (not just within float32 keys).
        np.testing.assert_array_equal(b[axis][observed], a[axis][observed])
    filled, _ = addon.scene.take_data.read(root)
    still_missing = filled.missing.T
    assert still_missing.any()  # the edge gap
    assert np.isnan(b[0][still_missing]).all() or (b[:, still_missing] == 0).all()
    assert np.isfinite(b[0][take.missing.T & ~still_missing]).all()


def test_export_keeps_an_edited_observed_key(squat, addon, tmp_path):
    path, root = squat
    take = addon.core.read_c3d(str(path))
    marker = next(m for m in range(take.n_markers) if not take.missing[:, m].all())
    frame = int(np.flatnonzero(~take.missing[:, marker])[0])
    obj = addon.scene.take_data.markers(root)[marker]
    curve = addon.scene.anim_compat.find_fcurve(obj, "location", 0)
    first = addon.scene.take_data.frame_start(root)
    point = next(p for p in curve.keyframe_points if int(p.co[0]) == first + frame)
    point.co[1] += 0.01  # the animator moved this key by 1 cm
    out = tmp_path / "edited.c3d"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}
    written = addon.core.read_c3d(str(out))
    assert written.positions[frame, marker, 0] == pytest.approx(take.positions[frame, marker, 0] + 10.0, abs=1e-3)
    others = ~take.missing
    others[frame, marker] = False
    np.testing.assert_array_equal(written.positions[others], take.positions[others])


def test_export_never_replaces_the_source_by_default(squat, addon, tmp_path):
    path, _ = squat
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.export_c3d(filepath=str(path))
    assert_error_report(excinfo, "source")


def test_fill_runs_in_a_job_that_can_be_cancelled(squat, addon):
    """The interactive fill's worker: Esc sets ``cancelled``; core stops before the next gap event."""
    _, root = squat
    take, _ = addon.scene.take_data.read_for_fill(root)
    gaps = addon.core.find_gaps(take.missing)
    fill_ops = addon.operators.fill
    job = fill_ops.FillPlan(root, take, gaps, "linear", None, fill_ops.FillSettings()).job()
    calls = []

    def progress(done, total):
        calls.append(done)
        if done == 3:
            job.cancelled = True
        return type(job).progress(job, done, total)

    job.progress = progress
    job.start()
    job._thread.join(30)
    assert not job.running and job.error is None
    reasons = {r.reason for r in job.result.unfilled}
    assert "cancelled" in reasons
    assert 0 < job.result.n_filled_gaps < len(gaps)


def test_fill_and_remove_are_undoable_operators(addon):
    """Blender pushes an undo step for operators with the UNDO flag. Headless bpy has no window and
    no undo stack (``bpy.ops.ed.undo.poll()`` is False), so the undo itself is not run here; the exact
    restore is tested through remove_fill above."""
    for cls in (addon.operators.fill.MOCAP_GAPFILL_OT_fill_gaps, addon.operators.fill.MOCAP_GAPFILL_OT_remove_fill,
                addon.operators.import_c3d.MOCAP_GAPFILL_OT_import_c3d):
        assert {'REGISTER', 'UNDO'} <= cls.bl_options


def test_refresh_after_editing_keys_by_hand(squat, addon):
    """Deleting observed keys by hand makes a new gap; Refresh lists it and shows the marker missing."""
    _, root = squat
    obj = addon.scene.take_data.markers(root)[0]
    settings = bpy.context.scene.mocap_gapfill
    before = {(i.marker, i.start, i.stop) for i in settings.gaps}
    frames = [root["mocap_frame_start"] + k for k in range(1000, 1010)]
    for axis in range(3):
        curve = addon.scene.anim_compat.find_fcurve(obj, "location", axis)
        for frame in frames:
            point = next(p for p in curve.keyframe_points if p.co[0] == frame)
            curve.keyframe_points.remove(point)
    assert bpy.ops.mocap_gapfill.refresh_gaps() == {'FINISHED'}
    after = {(i.marker, i.start, i.stop) for i in settings.gaps}
    assert after - before == {(obj.name, 1000, 1010)}
    bpy.context.scene.frame_set(frames[5])
    assert obj.empty_display_size <= 1e-4


def test_data_driven_fill_with_the_library_prior(scene, addon, prior_dir, tmp_path):
    """library + this take: a 41-marker take with a real-length gap filled from a library prior."""
    core = addon.core
    method = next((m for m in ('DATADRIVEN', 'AUTO') if m.lower() in core.METHODS), None)
    if method is None:
        pytest.skip("no prior-based fill method registered in core yet")
    library = tmp_path / "library"
    library.mkdir()
    os.symlink(data_file("c3d41", "HDM_dg_06-03_03_120.c3d"), library / "dg.c3d")
    os.symlink(data_file("c3d41", "cmu_dribble_shoot_basketball.c3d"), library / "dribble.c3d")
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    prefs.library_folders.clear()
    prefs.library_folders.add().path = str(library)
    assert bpy.ops.mocap_gapfill.build_prior() == {'FINISHED'}
    take = core.read_c3d(str(data_file("c3d41", "02_01.c3d")))
    positions = take.positions.copy()
    elbow = take.index("LELB")
    positions[100:160, elbow] = np.nan
    gappy = tmp_path / "walk_gap.c3d"
    core.write_c3d(take.with_positions(positions), str(gappy))
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(gappy))
    assert bpy.ops.mocap_gapfill.fill_gaps(method=method, prior_source='LIBRARY') == {'FINISHED'}
    item = next(i for i in scene.mocap_gapfill.gaps if i.marker == "LELB" and i.start == 100)
    assert item.status == 'FILLED'
    filled, generated = addon.scene.take_data.read(scene.mocap_gapfill.take)
    assert generated[100:160, elbow].all()
    error_cm = np.linalg.norm(filled.positions[100:160, elbow] - take.positions[100:160, elbow], axis=1).mean() / 10
    assert error_cm < 10.0, f"fill error {error_cm:.1f} cm"


def test_invoke_runs_straight_through_in_background(squat, addon):
    """INVOKE_DEFAULT (the panel's button) without a window fills at once instead of going modal."""
    assert bpy.app.background
    assert bpy.ops.mocap_gapfill.fill_gaps('INVOKE_DEFAULT', method='LINEAR') == {'FINISHED'}
    assert any(i.status == 'FILLED' for i in bpy.context.scene.mocap_gapfill.gaps)


def test_a_method_core_does_not_have_is_absent(squat, addon, monkeypatch):
    methods = dict(addon.core.METHODS)
    methods.pop("rigid", None)
    ids = [item[0] for item in addon.scene.options.method_items(methods)]
    assert 'RIGID' not in ids and 'LINEAR' in ids
    assert [item[0] for item in addon.scene.options.method_items({})] == ['NONE']
    with pytest.raises(TypeError):  # not in the enum: Blender refuses the value itself
        bpy.ops.mocap_gapfill.fill_gaps(method='NOPE')


def test_a_gap_core_fills_in_part_can_be_removed(squat, addon, monkeypatch):
    """core may fill part of a gap and report it unfilled ("left missing"): its keys are recorded,
    so Remove Fill is enabled and takes them away."""
    _, root = squat
    real_fill = addon.operators.fill.core_fill

    def fill_in_part(take, gaps, **kwargs):
        result = real_fill(take, gaps, **kwargs)
        report = next(r for r in result.reports if r.filled and r.stop - r.start >= 4)
        marker = take.labels.index(report.marker)
        result.filled[(report.start + report.stop) // 2:report.stop, marker] = False
        report.filled, report.reason = False, "left missing (simulated)"
        return result

    monkeypatch.setattr(addon.operators.fill, "core_fill", fill_in_part)
    settings = bpy.context.scene.mocap_gapfill
    first = next(g for g in settings.gaps if g.stop - g.start >= 4)
    settings.is_refreshing = True
    settings.gap_index = list(settings.gaps).index(first)
    settings.is_refreshing = False
    key = (first.marker_index, first.start, first.stop)
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR', scope='SELECTED_GAP') == {'FINISHED'}
    row = next(g for g in settings.gaps if (g.marker_index, g.start, g.stop) == key)
    assert row.status == 'PARTIAL'
    assert row.missing == key[2] - (key[1] + key[2]) // 2
    assert bpy.ops.mocap_gapfill.remove_fill.poll()
    assert bpy.ops.mocap_gapfill.remove_fill(scope='ALL') == {'FINISHED'}
    assert addon.scene.take_data.key_masks(root)[1].sum() == 0


def _spy(monkeypatch, module, change=None):
    """Wrap ``module.core_fill``: record each call's options (the fields of its ``settings``
    included) and result, optionally ``change`` it."""
    calls = []
    real_fill = module.core_fill

    def spy(take, gaps, **kwargs):
        result = real_fill(take, gaps, **kwargs)
        if change is not None:
            change(take, result)
        settings = kwargs.get("settings")
        calls.append(({**kwargs, **(dataclasses.asdict(settings) if settings else {})}, result))
        return result

    monkeypatch.setattr(module, "core_fill", spy)
    return calls


def test_min_confidence_and_workers_reach_core(squat, addon, monkeypatch):
    """The Min Confidence setting (0: off) and the Workers preference go to every fill; gaps the
    minimum leaves unfilled stay unfilled in the list, with core's reason."""
    _, root = squat
    settings = bpy.context.scene.mocap_gapfill
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    calls = _spy(monkeypatch, addon.operators.fill)
    prefs.workers = 1
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    assert calls[-1][0]["min_confidence"] is None and calls[-1][0]["workers"] == 1
    bpy.ops.mocap_gapfill.remove_fill()
    settings.min_confidence = 0.99
    prefs.workers = 2
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    kwargs, result = calls[-1]
    assert kwargs["min_confidence"] == pytest.approx(0.99) and kwargs["workers"] == 2
    below = [r for r in result.reports if "below the minimum" in r.reason]
    assert below and all(not r.filled for r in below)
    rows = {(g.marker, g.start, g.stop): g for g in settings.gaps}
    assert all(rows[r.marker, r.start, r.stop].status == 'UNFILLED' for r in below)
    assert root["mocap_last_fill"]["not_filled"] >= len(below)
    calls = _spy(monkeypatch, addon.operators.fill)
    settings.is_refreshing = True
    settings.gap_index = next(k for k, g in enumerate(settings.gaps) if g.status == 'UNFILLED' and not g.edge)
    settings.is_refreshing = False
    bpy.ops.mocap_gapfill.fill_gap(method='LINEAR')
    assert calls[-1][0]["min_confidence"] == pytest.approx(0.99) and calls[-1][0]["workers"] == 2
    settings.min_confidence = 0.0
    bpy.ops.mocap_gapfill.fill_gap(method='LINEAR')
    assert calls[-1][0]["min_confidence"] is None
    assert settings.gaps[settings.gap_index].status in ('FILLED', 'LOW_CONFIDENCE')


def test_a_low_confidence_fill_is_counted_and_listed(squat, addon, monkeypatch):
    """core flags a fill low confidence: the record keeps core's confidence_mean and the flag, the
    list shows LOW_CONFIDENCE, the summary counts it."""
    _, root = squat
    flagged = []

    def flag_one(take, result):
        report = next(r for r in result.reports if r.filled)
        report.low_confidence = True  # what core does below its threshold (simulated on a real fill)
        report.info["confidence_mean"] = 0.1234
        flagged.append(report)

    _spy(monkeypatch, addon.operators.fill, flag_one)
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    report = flagged[0]
    assert root["mocap_last_fill"]["low_confidence"] == 1
    row = next(g for g in bpy.context.scene.mocap_gapfill.gaps
               if (g.marker, g.start, g.stop) == (report.marker, report.start, report.stop))
    assert row.status == 'LOW_CONFIDENCE' and row.confidence == pytest.approx(0.1234)
    others = [g for g in bpy.context.scene.mocap_gapfill.gaps if g.status == 'FILLED']
    assert others and all(g.confidence > 0 for g in others)


def test_an_older_record_without_the_flag_is_judged_by_its_confidence(squat, addon):
    _, root = squat
    take_data = addon.scene.take_data
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    records = take_data.fill_records(root)
    key = next(iter(records))
    records[key] = {"method": "linear", "confidence": 0.05}  # as written before the flag existed
    root[take_data.FILLS] = records
    addon.scene.gap_list.refresh(bpy.context.scene, root)
    marker, start, stop = (int(p) for p in key.split("|"))
    row = next(g for g in bpy.context.scene.mocap_gapfill.gaps
               if (g.marker_index, g.start, g.stop) == (marker, start, stop))
    assert row.status == 'LOW_CONFIDENCE'


def test_gaps_core_fills_in_part_show_how_many_samples_are_left(squat, addon, monkeypatch):
    """On squat.c3d core leaves the unsupported samples of a few gaps missing (a real partial fill)."""
    calls = _spy(monkeypatch, addon.operators.fill)
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    result = calls[-1][1]
    labels = addon.scene.take_data.labels(bpy.context.scene.mocap_gapfill.take)
    rows = {(g.marker, g.start, g.stop): g for g in bpy.context.scene.mocap_gapfill.gaps}
    partial = 0
    for report in result.reports:
        filled = result.filled[report.start:report.stop, labels.index(report.marker)]
        row = rows[report.marker, report.start, report.stop]
        if filled.any() and not filled.all():
            partial += 1
            assert row.status == 'PARTIAL' and row.missing == int((~filled).sum()) and not report.filled
        elif filled.all():
            assert row.status == 'FILLED' and row.missing == 0
    assert partial > 0
