"""Panels, the gap list and preferences drawn into a recording layout: no take, with gaps, after a fill."""
from __future__ import annotations

from types import SimpleNamespace

import bpy

from .conftest import data_file, forbid_disk
from .layout_recorder import Layout


def draw(panel_cls, context=None):
    layout = Layout()
    panel_cls.draw(SimpleNamespace(layout=layout), context or bpy.context)
    return layout


def panels(addon):
    p = addon.ui.panels
    return p.MOCAP_GAPFILL_PT_take, p.MOCAP_GAPFILL_PT_gaps, p.MOCAP_GAPFILL_PT_fill


def test_panels_are_in_the_mocap_tab(addon):
    for cls in panels(addon):
        assert (cls.bl_space_type, cls.bl_region_type, cls.bl_category) == ('VIEW_3D', 'UI', "Mocap")
        assert cls.is_registered


def test_no_take(scene, addon):
    take_panel, gaps_panel, fill_panel = panels(addon)
    assert not gaps_panel.poll(bpy.context) and not fill_panel.poll(bpy.context)
    layout = draw(take_panel)
    assert "No take in the scene" in layout.labels()
    assert "mocap_gapfill.import_c3d" in layout.operators()
    assert "mocap_gapfill.export_c3d" not in layout.operators()


def test_with_gaps(squat, addon):
    take_panel, gaps_panel, fill_panel = panels(addon)
    settings = bpy.context.scene.mocap_gapfill
    assert gaps_panel.poll(bpy.context) and fill_panel.poll(bpy.context)
    text = draw(take_panel).text()
    assert "squat.c3d" in text and "Markers: 53" in text and "Rate: 120 Hz" in text
    assert f"Frames: {squat['mocap_n_frames']}" in text
    assert f"{settings.missing_percent:.1f} % in the file" in text
    layout = draw(gaps_panel)
    n = len(settings.gaps)
    assert f"{n} gaps, {n} unfilled" in layout.labels()
    assert layout.lists() == [("MOCAP_GAPFILL_UL_gaps", "gaps", "gap_index")]
    layout = draw(fill_panel)
    assert {"method", "scope", "max_gap", "prior_source"} <= set(layout.props())
    button = draw(fill_panel).operators()["mocap_gapfill.fill_gaps"]
    assert button.props == {}  # the operator reads the scene settings itself
    settings.prior_source = 'LIBRARY'
    assert any("library prior" in label for label in draw(fill_panel).labels())


def test_the_fill_button_uses_the_scene_settings(squat, addon):
    settings = bpy.context.scene.mocap_gapfill
    settings.method, settings.max_gap = 'LINEAR', 0.05
    assert bpy.ops.mocap_gapfill.fill_gaps() == {'FINISHED'}
    filled = [g for g in settings.gaps if g.status == 'FILLED']
    assert filled and {g.method for g in filled} == {"linear"}
    assert all(g.seconds <= 0.05 + 1e-9 for g in filled)
    assert any(g.seconds > 0.05 and g.status == 'UNFILLED' for g in settings.gaps)
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}  # scope from the settings too: ALL
    assert all(g.status == 'UNFILLED' for g in settings.gaps)


def test_drawing_never_touches_the_disk(squat, addon, monkeypatch):
    """The prior cache's summary is kept (register, after a build): draw reads no file, makes no folder."""
    import os

    settings = bpy.context.scene.mocap_gapfill
    settings.prior_source = 'LIBRARY'
    prefs = bpy.context.preferences.addons[addon.__name__].preferences

    forbid_disk(monkeypatch, (os, "makedirs"), (addon.core.prior, "read_manifest"))
    for panel in panels(addon):
        draw(panel)
    layout = Layout()
    type(prefs).draw(SimpleNamespace(layout=layout, library_folders=prefs.library_folders), bpy.context)
    assert any("library prior" in label for label in layout.labels())


def test_after_a_fill(squat, addon):
    take_panel, gaps_panel, _ = panels(addon)
    settings = bpy.context.scene.mocap_gapfill
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    unfilled = sum(1 for g in settings.gaps if g.status != 'FILLED')
    assert 0 < unfilled < len(settings.gaps)  # squat has an edge gap linear cannot fill
    assert f"{len(settings.gaps)} gaps, {unfilled} unfilled" in draw(gaps_panel).labels()
    assert 0 < settings.missing_percent < settings.observed_missing_percent
    assert f"{settings.missing_percent:.1f} % now" in draw(take_panel).text()
    settings.gap_index = next(k for k, g in enumerate(settings.gaps) if g.status == 'FILLED')
    assert any(label.startswith("Status: linear 0.") or label.startswith("Status: linear 1.")
               for label in draw(gaps_panel).labels())


def test_gap_list_rows_filter_and_sort(squat, addon):
    ul = addon.ui.panels.MOCAP_GAPFILL_UL_gaps
    settings = bpy.context.scene.mocap_gapfill
    items = settings.gaps
    row = Layout()
    ul.draw_item(None, bpy.context, row, settings, items[0], 0, settings, "gap_index")
    assert [r[0] for r in row.item_records()[:4]] == [
        items[0].marker, f"{items[0].frame_start}\u2013{items[0].frame_end}", f"{items[0].seconds:.2f} s", "unfilled"]
    run = filter_runner(ul, settings)

    shown, _ = run(filter_name="LFHD")
    assert shown and all(items[i].marker == "LFHD" for i in shown)
    assert len(shown) == sum(1 for i in items if i.marker == "LFHD")
    part = next(i.body_part for i in items if i.body_part != "other")
    shown, _ = run(filter_part=part)
    assert len(shown) == sum(1 for i in items if i.body_part == part)
    assert {items[i].marker for i in shown} <= set(addon.core.markerset.BODY_PARTS[part])
    _, order = run(sort_key='LENGTH')
    by_position = sorted(range(len(items)), key=lambda i: order[i])
    lengths = [items[i].stop - items[i].start for i in by_position]
    assert lengths == sorted(lengths, reverse=True)


def filter_runner(ul, settings):
    """``run(**state)``: the list's (shown indices, order) with the scene settings' filter and sort
    set to ``state`` (the rest at their defaults)."""
    def run(**state):
        values = dict(filter_name="", filter_part='ALL', filter_status='ALL', sort_key='MARKER', sort_reverse=False)
        values.update(state)
        for name, value in values.items():
            setattr(settings, name, value)
        # UIList.bitflag_filter_item is 1 << 30 in every Blender version
        flags, order = ul.filter_items(SimpleNamespace(bitflag_filter_item=1 << 30), bpy.context, settings, "gaps")
        return [i for i, f in enumerate(flags) if f], order
    return run


def _row(ul, settings, item):
    """(text, icon, share, alert) of the row's marker, frames, seconds and status (the status icon
    is a button: its tooltip gives the reason)."""
    layout = Layout()
    ul.draw_item(None, bpy.context, layout, settings, item, 0, settings, "gap_index")
    return layout.item_records()[:4]


def test_gap_list_row_gives_marker_frames_seconds_and_status_their_own_columns(squat, addon):
    """At the default sidebar width one row of labels cut the marker ("LI..."), ran the frames into
    the seconds ("560-6060.39 s") and cut the status: each now has its own split column."""
    ul = addon.ui.panels.MOCAP_GAPFILL_UL_gaps
    settings = bpy.context.scene.mocap_gapfill
    item = max(settings.gaps, key=lambda g: g.frame_end)
    (marker, frames, seconds, status) = _row(ul, settings, item)
    assert marker[0] == item.marker and frames[0] == f"{item.frame_start}\u2013{item.frame_end}"
    assert seconds[0] == f"{item.seconds:.2f} s" and status[:2] == ("unfilled", 'CANCEL')
    wide, px = addon.ui.panels.WIDE_LIST_PX, addon.ui.panels.text_px  # no region here: a wide list
    assert marker[2] * wide >= px(marker[0]) and frames[2] * wide >= px(frames[0])
    assert seconds[2] * wide >= px(seconds[0]) and status[2] * wide >= px(status[0]) + 22
    assert abs(marker[2] + frames[2] + seconds[2] + status[2] - 1.0) < 1e-9  # four columns, the whole row


def test_gap_list_statuses_low_confidence_and_partial(squat, addon):
    ul = addon.ui.panels.MOCAP_GAPFILL_UL_gaps
    settings = bpy.context.scene.mocap_gapfill
    items = settings.gaps
    statuses = ('FILLED', 'LOW_CONFIDENCE', 'PARTIAL', 'UNFILLED')
    for item, status in zip(items, statuses):
        item.status, item.method, item.confidence, item.missing = status, "auto", 0.21, 3
    rows = [_row(ul, settings, item)[3] for item in items[:4]]
    icons = {i.identifier for i in bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items}
    assert set(addon.ui.panels.STATUS_ICONS.values()) <= icons  # Blender would refuse an unknown icon
    assert set(addon.ui.panels.STATUS_ICONS) == {i.identifier for i in
                                                 type(items[0]).bl_rna.properties["status"].enum_items}
    assert rows[0][:2] == ("auto 0.21", 'CHECKMARK') and not rows[0][3]
    assert rows[1][:2] == ("auto 0.21", 'ERROR') and rows[1][3]  # drawn as an alert
    assert rows[2][:2] == ("3 left", 'ERROR') and not rows[2][3]
    settings.is_refreshing = True
    settings.gap_index = 1
    settings.is_refreshing = False
    assert "Status: auto 0.21, low confidence: check the fill" in draw(panels(addon)[1]).labels()
    settings.gap_index = 2
    assert any("3 of" in label and "still missing" in label for label in draw(panels(addon)[1]).labels())
    assert "1 low confidence" in draw(panels(addon)[1]).labels()

    run = filter_runner(ul, settings)

    assert run(filter_status='LOW_CONFIDENCE')[0] == [1]
    assert run(filter_status='PARTIAL')[0] == [2]
    assert run(filter_status='FILLED')[0] == [0]
    assert 0 not in run(filter_status='TODO')[0] and {1, 2, 3} <= set(run(filter_status='TODO')[0])
    _, order = run(sort_key='STATUS')
    by_position = sorted(range(len(items)), key=lambda i: order[i])
    ranks = [('UNFILLED', 'PARTIAL', 'LOW_CONFIDENCE', 'FILLED').index(items[i].status) for i in by_position]
    assert ranks == sorted(ranks) and by_position[-1] == 0


def test_min_confidence_is_a_fill_setting(squat, addon):
    layout = draw(panels(addon)[2])
    assert "min_confidence" in layout.props()


def test_preferences(scene, addon, prior_dir):
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    prefs.library_folders.clear()
    layout = Layout()
    addon.scene.library.refresh_summary()  # what register does (prior_dir moved the cache)
    type(prefs).draw(SimpleNamespace(layout=layout, library_folders=prefs.library_folders), bpy.context)
    assert "mocap_gapfill.library_folder_add" in layout.operators()
    assert "no library prior built" in layout.labels()
    assert "workers" in layout.props()
    import os
    assert type(prefs).bl_rna.properties["workers"].default == max(1, os.cpu_count() - 1)
    assert type(prefs).bl_rna.properties["workers"].hard_min == 1
    assert any(str(prior_dir) in label for label in layout.labels())


def test_two_takes_the_list_follows_the_active_one(squat, addon):
    _, gaps_panel, _ = panels(addon)
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("c3d41", "02_01.c3d")))
    walk = bpy.context.scene.mocap_gapfill.take
    # 02_01's one residual-0 sample (RWRA, sample 338) is a fill the file marks: its only row, filled.
    assert walk != squat and [(g.marker, g.status) for g in bpy.context.scene.mocap_gapfill.gaps] == [("RWRA", 'FILLED')]
    bpy.context.view_layer.objects.active = squat
    assert "The list shows another take: refresh it" in draw(gaps_panel).labels()
    bpy.ops.mocap_gapfill.refresh_gaps()
    assert bpy.context.scene.mocap_gapfill.take == squat and len(bpy.context.scene.mocap_gapfill.gaps) == 147
    assert "147 gaps, 147 unfilled" in draw(gaps_panel).labels()


def test_gap_list_rows_fit_the_sidebar_they_are_drawn_in(squat, addon):
    """Blender 4.3's default sidebar (a 279 px region) cut marker names ("LST...", "R_S...") and
    frame ranges ("2311-2..."): the marker and frame columns are now as wide as the longest name
    and range of the list, measured in the UI font; a wider list adds the buttons, the length and
    the status text in that order."""
    panels_module = addon.ui.panels
    ul = panels_module.MOCAP_GAPFILL_UL_gaps
    settings = bpy.context.scene.mocap_gapfill
    item = max(settings.gaps, key=lambda g: g.frame_end)
    frames = f"{item.frame_start}\u2013{item.frame_end}"

    def row_at(width):
        context = SimpleNamespace(region=SimpleNamespace(width=width), preferences=bpy.context.preferences,
                                  scene=bpy.context.scene)
        layout = Layout()
        ul.draw_item(None, context, layout, settings, item, 0, settings, "gap_index")
        return layout.item_records()

    narrow = row_at(279)
    assert [r[0] for r in narrow[:3]] == [item.marker, frames, ""] and narrow[2][1] == 'CANCEL', narrow
    width = 279 - panels_module.LIST_MARGIN_PX
    assert narrow[0][2] * width >= panels_module.text_px(max((g.marker for g in settings.gaps), key=len))
    assert narrow[1][2] * width >= panels_module.text_px(frames)
    wide = row_at(600)
    assert [r[0] for r in wide[:4]] == [item.marker, frames, f"{item.seconds:.2f} s", "unfilled"], wide
    px = panels_module.text_px
    marker_px, frames_px = px("R_SHANK_1X"), px("123456\u2013123999")  # ~10 characters, 6 digits
    plans = [panels_module.row_plan(w, marker_px, frames_px) for w in range(100, 700, 10)]
    for before, after in zip(plans, plans[1:]):  # columns appear in order as the list widens
        assert (before.buttons <= after.buttons and before.seconds <= after.seconds
                and before.status_text <= after.status_text)
    assert all(p.buttons for p in plans if p.seconds) and all(p.seconds for p in plans if p.status_text)
    columns = panels_module.row_plan(width, marker_px, frames_px)  # the list in the 4.3 window
    assert columns.shares[0] * width >= marker_px and columns.shares[1] * width >= frames_px
    assert not columns.buttons  # the row's buttons are below the list there


def test_the_fill_panel_shows_a_running_fill_with_a_cancel_button(squat, addon):
    _, _, fill_panel = panels(addon)
    job = addon.operators.long_job.Job(lambda progress: None)
    job.done, job.total = 3, 10
    addon.scene.running.start(job, "Fill Gaps", "gap events")
    try:
        layout = draw(fill_panel)
        bars = [r for r in layout.records if r[0] == "progress"]
        assert bars and bars[0][1].startswith("3 of 10 gap events") and bars[0][2] == 0.3, layout.records
        assert "mocap_gapfill.cancel_job" in layout.operators()
        assert "mocap_gapfill.fill_gaps" not in layout.operators()
        assert not bpy.ops.mocap_gapfill.fill_gaps.poll()  # one job at a time
        assert bpy.ops.mocap_gapfill.cancel_job() == {'FINISHED'} and job.cancelled
    finally:
        addon.scene.running.end()
    assert "mocap_gapfill.fill_gaps" in draw(fill_panel).operators()


def test_the_fill_summary_stays_until_the_take_changes(squat, addon):
    _, gaps_panel, fill_panel = panels(addon)
    settings = bpy.context.scene.mocap_gapfill
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    last = squat[addon.scene.take_data.LAST_FILL]
    text = " ".join(draw(fill_panel).labels())
    assert f"Filled {last['filled']} of {last['gaps']} gaps in" in text and "Methods: linear" in text, text
    assert f"{last['not_filled']} not filled" in text
    bpy.ops.mocap_gapfill.refresh_gaps()  # the same rows: the summary stays
    assert "Filled " in " ".join(draw(fill_panel).labels())
    row = next(k for k, g in enumerate(settings.gaps) if g.reason)
    settings.gap_index = row
    assert f"Why: {settings.gaps[row].reason}" in " ".join(draw(gaps_panel).labels())  # wrapped in full
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}
    assert "Filled " not in " ".join(draw(fill_panel).labels())


def test_a_new_take_starts_with_the_whole_list(squat, addon):
    settings = bpy.context.scene.mocap_gapfill
    settings.filter_status, settings.sort_key, settings.filter_name = 'UNFILLED', 'LENGTH', "LF"
    settings.gap_index = 3
    reports = []
    path = data_file("c3d41", "02_01.c3d")
    assert addon.operators.import_c3d.load(bpy.context, [str(path)], report=lambda kind, text: reports.append(text)) \
        == {'FINISHED'}
    assert (settings.filter_status, settings.sort_key, settings.filter_name, settings.gap_index) == \
        ('ALL', 'MARKER', "", -1)
    # One count of gaps: the import report's is the list's (02_01's one gap the file filled itself).
    assert ", 1 gaps, 1 filled in the file " in reports[-1] and len(settings.gaps) == 1, reports
    take = draw(panels(addon)[0]).labels()
    assert "Gaps: 1, 0 unfilled" in take


def test_the_jump_buttons_stay_in_place_from_row_to_row(squat, addon):
    """Clicking the next-gap button again and again: what is drawn above it is the same whichever row
    is selected (the selected row's wrapped details, as long as its reason, are below it)."""
    _, gaps_panel, _ = panels(addon)
    settings = bpy.context.scene.mocap_gapfill
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    with_reason = next(k for k, g in enumerate(settings.gaps) if g.reason)
    without = next(k for k, g in enumerate(settings.gaps) if not g.reason)

    def above_the_jump_buttons(index):
        settings.gap_index = index
        records = draw(gaps_panel).records
        jump = next(k for k, r in enumerate(records) if r[0] == "operator" and r[1] == "mocap_gapfill.jump_to_gap")
        return [r[:2] for r in records[:jump]]

    above = above_the_jump_buttons(with_reason)
    assert ("template_list", "MOCAP_GAPFILL_UL_gaps") in above
    assert above == above_the_jump_buttons(without) == above_the_jump_buttons(-1)
