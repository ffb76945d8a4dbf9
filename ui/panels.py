"""The "Mocap" tab of the 3D Viewport sidebar, the gap list, and the File > Import / Export entries.

Everything is drawn to read at Blender's default sidebar width and UI scale: the gap list's columns
are as wide as the longest marker name and frame range they hold (measured with the UI font), long
lines are wrapped, and the filter and sort of the list are drawn in the panel, not behind the list's
hidden options. The Fill panel shows a running fill's progress with a Cancel button, and the last
fill's summary until the take changes again.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

import blf
import bpy

from ..scene import gap_list, library, running, take_data

STATUS_ICONS = {'UNFILLED': 'CANCEL', 'PARTIAL': 'ERROR', 'LOW_CONFIDENCE': 'ERROR', 'FILLED': 'CHECKMARK'}
STATUS_ORDER = ('UNFILLED', 'PARTIAL', 'LOW_CONFIDENCE', 'FILLED')  # sort by status: most to do first
ICON_PX = 22
PAD_PX = 16  # a label's text margins inside its column (0.4 widget units each side)
# The sidebar's width less a list row's: the tab strip, the panel's and the list's borders and the
# scroll bar (a row highlight of 204 of 291 px in Blender 4.3's default sidebar at pixel scale 1.04).
LIST_MARGIN_PX = 84
WIDE_LIST_PX = 1000.0
FONT_POINTS = 11.0  # Blender's default widget font size


def text_px(text: str, context=None) -> float:
    """Width of ``text`` in the UI font at UI scale 1, in pixels."""
    prefs = getattr(context or bpy.context, "preferences", None)
    styles = getattr(prefs, "ui_styles", None)
    points = styles[0].widget.points if styles else FONT_POINTS
    blf.size(0, points)
    return blf.dimensions(0, text)[0]


@dataclass(frozen=True)
class RowPlan:
    """The columns of a gap-list row at one list width: ``shares`` of the width for the marker, the
    frame range and (when ``seconds``) the length; the rest holds the status icon, its text (when
    ``status_text``) and the row's Fill / Remove buttons (when ``buttons``)."""

    shares: tuple[float, ...]
    seconds: bool
    status_text: bool
    buttons: bool


def row_plan(width: float, marker_px: float, frames_px: float) -> RowPlan:
    """What fits in a row ``width`` pixels wide (UI scale 1) whose longest marker name and frame
    range are ``marker_px`` and ``frames_px`` wide: the marker and the whole frame range always,
    then the row's buttons, the length and the status text as room allows (a narrow sidebar shows
    them below the list)."""
    marker, frames = marker_px + PAD_PX, frames_px + PAD_PX
    seconds, status, buttons = 48.0, 100.0, 2 * ICON_PX
    width = max(float(width), 1.0)
    used = marker + frames + ICON_PX
    show_buttons = used + buttons <= width
    used += buttons * show_buttons
    show_seconds = used + seconds <= width
    used += seconds * show_seconds
    show_status = used + status <= width
    shares = (marker / width, frames / width) + ((seconds / width,) if show_seconds else ())
    if sum(shares) >= 0.92:  # narrower than the columns: keep their proportions, the icon its room
        shares = tuple(share / sum(shares) * 0.9 for share in shares)
    return RowPlan(shares, show_seconds, show_status, show_buttons)


def frames_text(item) -> str:
    return f"{item.frame_start}\u2013{item.frame_end}"


_column_px: dict = {}  # (list generation, UI font size) -> (marker px, frames px): one owner, this module


def column_px(context, settings) -> tuple[float, float]:
    """The widths of the longest marker name and frame range of the list (measured once per rebuild)."""
    prefs = getattr(context, "preferences", None)
    key = (settings.list_generation, len(settings.gaps),
           prefs.ui_styles[0].widget.points if prefs is not None else FONT_POINTS)
    if key not in _column_px:
        names = {g.marker for g in settings.gaps}
        ranges = {frames_text(g) for g in settings.gaps}
        _column_px.clear()
        _column_px[key] = (max((text_px(n, context) for n in names), default=0.0),
                           max((text_px(r, context) for r in ranges), default=0.0))
    return _column_px[key]


def wrap(text: str, width: float, context=None) -> list[str]:
    """``text`` broken at spaces into lines at most ``width`` pixels wide (UI scale 1)."""
    lines, line = [], ""
    for word in text.split():
        candidate = f"{line} {word}" if line else word
        if line and text_px(candidate, context) > width:
            lines.append(line)
            line = word
        else:
            line = candidate
    return lines + ([line] if line else [])


def wrapped_labels(layout, text: str, width: float, context=None, icon='NONE') -> None:
    col = layout.column(align=True)
    for k, line in enumerate(wrap(text, width - (ICON_PX if icon != 'NONE' else 0), context)):
        col.label(text=line, icon=icon if k == 0 else 'BLANK1' if icon != 'NONE' else 'NONE')


def percent_text(value: float) -> str:
    """A percentage with one decimal; a small non-zero share is never shown as 0.0."""
    return "< 0.1" if 0.0 < value < 0.05 else f"{value:.1f}"


def list_width(context) -> float:
    """The gap list's width in pixels at UI scale 1, estimated from the region it is drawn in
    (without a region, e.g. drawn from a script, wide enough for every column)."""
    if getattr(context, "region", None) is None:
        return WIDE_LIST_PX
    scale = context.preferences.system.ui_scale or 1.0
    return context.region.width / scale - LIST_MARGIN_PX


def status_text(item) -> str:
    """The status in words (below the list, for the selected gap)."""
    if item.status in ('FILLED', 'LOW_CONFIDENCE') and item.method == "file":
        return "filled in the file"  # marked by the C3D file (residual 0 / add-on group), no confidence
    if item.status == 'FILLED':
        return f"{item.method} {item.confidence:.2f}"
    if item.status == 'LOW_CONFIDENCE':
        return f"{item.method} {item.confidence:.2f}, low confidence: check the fill"
    if item.status == 'PARTIAL':
        return f"partly filled, {item.missing} of {item.stop - item.start} samples still missing"
    return "unfilled"


def short_status(item) -> str:
    """The status in a few characters (the list row): method and confidence, or samples left."""
    if item.status in ('FILLED', 'LOW_CONFIDENCE'):
        return "file" if item.method == "file" else f"{item.method} {item.confidence:.2f}"
    if item.status == 'PARTIAL':
        return f"{item.missing} left"
    return "unfilled"


def row_columns(layout, shares):
    """Nested splits giving each of ``shares`` (parts of the row's width) a column; yields the
    columns, then one row holding the rest of the width."""
    left = 1.0
    for share in shares:
        split = layout.split(factor=share / left, align=True)
        yield split.row(align=True)
        layout, left = split, left - share
    yield layout.row(align=True)


class MOCAP_GAPFILL_UL_gaps(bpy.types.UIList):
    """Gaps: marker, frames, then seconds and status as room allows; the filter and sort are the
    scene settings' (drawn in the Gaps panel)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        settings = context.scene.mocap_gapfill
        plan = row_plan(list_width(context), *column_px(context, settings))
        columns = row_columns(layout, plan.shares)
        next(columns).label(text=item.marker)
        next(columns).label(text=frames_text(item))
        if plan.seconds:
            next(columns).label(text=f"{item.seconds:.2f} s")
        row = next(columns)
        row.alert = item.status == 'LOW_CONFIDENCE'
        # The status icon is a button so that hovering it shows the row's status and reason.
        row.operator("mocap_gapfill.select_gap", text=short_status(item) if plan.status_text else "",
                     icon=STATUS_ICONS[item.status], emboss=False).index = index
        if not plan.buttons:
            return
        row.operator("mocap_gapfill.fill_gap", text="", icon='MOD_SMOOTH', emboss=False).index = index
        if item.status != 'UNFILLED':
            row.operator("mocap_gapfill.remove_gap_fill", text="", icon='X', emboss=False).index = index

    def draw_filter(self, context, layout):
        draw_list_filter(layout, context.scene.mocap_gapfill)

    def filter_items(self, context, data, propname):
        return filter_and_sort(getattr(data, propname), data, self.bitflag_filter_item)


def filter_and_sort(items, settings, flag: int) -> tuple[list[int], list[int]]:
    """The list's (flags, new order) for the filter and sort of ``settings``."""
    helper = bpy.types.UI_UL_list
    flags = helper.filter_items_by_name(settings.filter_name, flag, items, "marker") \
        if settings.filter_name else [flag] * len(items)
    if settings.filter_part != 'ALL':
        flags = [f if item.body_part == settings.filter_part else 0 for f, item in zip(flags, items)]
    if settings.filter_status != 'ALL':
        wanted = set(STATUS_ORDER[:3]) if settings.filter_status == 'TODO' else {settings.filter_status}
        flags = [f if item.status in wanted else 0 for f, item in zip(flags, items)]
    keys = {
        'MARKER': lambda i: (items[i].marker, items[i].start),
        'START': lambda i: (items[i].start, items[i].marker),
        'LENGTH': lambda i: (-(items[i].stop - items[i].start), items[i].start),
        'STATUS': lambda i: (STATUS_ORDER.index(items[i].status), items[i].start),
    }
    order = sorted(range(len(items)), key=keys[settings.sort_key], reverse=settings.sort_reverse)
    new_order = [0] * len(items)
    for position, index in enumerate(order):
        new_order[index] = position
    return flags, new_order


def draw_list_filter(layout, settings) -> None:
    """The list's name filter, body part and status filters and sort, each where its text fits."""
    col = layout.column(align=True)
    col.prop(settings, "filter_name", text="", icon='VIEWZOOM')
    row = col.row(align=True)
    row.prop(settings, "filter_part", text="")
    row.prop(settings, "filter_status", text="")
    row = col.row(align=True)
    row.prop(settings, "sort_key", text="Sort")
    row.prop(settings, "sort_reverse", text="", icon='SORT_DESC' if settings.sort_reverse else 'SORT_ASC')


class MocapPanel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Mocap"


class TakePanel(MocapPanel):
    """A Mocap panel shown only when there is an active take."""

    @classmethod
    def poll(cls, context):
        return take_data.active_root(context) is not None


def gap_counts(settings) -> tuple[int, int, int]:
    """(gaps, unfilled or partly filled, low confidence) of the list: the one count of gaps the
    Take panel, the Gaps panel and the import report give."""
    gaps = settings.gaps
    unfilled = sum(1 for g in gaps if g.status in ('UNFILLED', 'PARTIAL'))
    return len(gaps), unfilled, sum(1 for g in gaps if g.status == 'LOW_CONFIDENCE')


class MOCAP_GAPFILL_PT_take(MocapPanel, bpy.types.Panel):
    bl_label = "Take"

    def draw(self, context):
        layout = self.layout
        root = take_data.active_root(context)
        if root is None:
            layout.label(text="No take in the scene", icon='INFO')
            layout.operator("mocap_gapfill.import_c3d", icon='IMPORT')
            return
        settings = context.scene.mocap_gapfill
        source = str(root.get("mocap_source", ""))
        first, n = take_data.frame_start(root), take_data.n_frames(root)
        col = layout.column(align=True)
        col.label(text=os.path.basename(source) or root.name, icon='FILE')
        col.label(text=f"Markers: {len(take_data.labels(root))}")
        col.label(text=f"Frames: {n} ({first}-{first + n - 1})")
        col.label(text=f"Rate: {float(root['mocap_rate']):g} Hz")
        if settings.take == root:
            n_gaps, unfilled, _ = gap_counts(settings)
            col.label(text=f"Gaps: {n_gaps}, {unfilled} unfilled")
            col.label(text=f"Missing: {percent_text(settings.observed_missing_percent)} % in the file, "
                           f"{percent_text(settings.missing_percent)} % now")
        if root.get("mocap_up_axis"):
            col.label(text=f"Up axis: file {root['mocap_up_axis']} ({root.get('mocap_up_cue', '')})")
        row = layout.row(align=True)
        row.prop(settings, "show_overlay", icon='CURVE_PATH')
        sub = row.row(align=True)
        sub.active = settings.show_overlay
        sub.prop(settings, "overlay_window", text="")
        row = layout.row(align=True)
        row.operator("mocap_gapfill.import_c3d", text="Import", icon='IMPORT')
        row.operator("mocap_gapfill.export_c3d", text="Export", icon='EXPORT')


class GapsPanel(TakePanel):
    """The gap list; drawn in the 3D Viewport's and the Graph Editor's sidebars. A mixin, not a
    registered panel: registering a subclass of a registered panel class hid the 3D Viewport's
    Gaps panel in Blender 4.3 (seen in the window test)."""

    bl_label = "Gaps"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.mocap_gapfill
        if settings.take != take_data.active_root(context):
            layout.label(text="The list shows another take: refresh it", icon='ERROR')
            layout.operator("mocap_gapfill.refresh_gaps", icon='FILE_REFRESH')
            return
        n_gaps, unfilled, low = gap_counts(settings)
        row = layout.row()
        row.label(text=f"{n_gaps} gaps, {unfilled} unfilled")
        row.operator("mocap_gapfill.refresh_gaps", text="", icon='FILE_REFRESH')
        if low:
            layout.label(text=f"{low} low confidence", icon='ERROR')
        if not n_gaps:
            layout.label(text="No gaps: every sample has a key", icon='CHECKMARK')
            return
        draw_list_filter(layout, settings)
        layout.template_list("MOCAP_GAPFILL_UL_gaps", "", settings, "gaps", settings, "gap_index", rows=8)
        selected = 0 <= settings.gap_index < n_gaps
        # Right under the list, before the selected row's details (as many lines as its reason): the
        # jump buttons stay under the cursor when clicked again and again.
        row = layout.row(align=True)
        row.operator("mocap_gapfill.jump_to_gap", text="", icon='TRIA_LEFT').direction = 'PREVIOUS'
        row.operator("mocap_gapfill.jump_to_gap", text="", icon='TRIA_RIGHT').direction = 'NEXT'
        if selected:
            row.operator_menu_enum("mocap_gapfill.fill_gap", "method", text="Fill This Gap", icon='MOD_SMOOTH')
            draw_selected(context, layout, settings.gaps[settings.gap_index])
        else:
            row.label(text="Select a row to fill one gap")


def draw_selected(context, layout, item) -> None:
    """The selected row in full, wrapped: marker, frames, status and why it is not (well) filled,
    then its fills from selected markers."""
    width = list_width(context)
    col = layout.column(align=True)
    col.label(text=f"{item.marker} ({item.body_part.replace('_', ' ')})")
    col.label(text=f"Frames {frames_text(item)}, {item.seconds:.2f} s{', edge gap' if item.edge else ''}")
    wrapped_labels(col, f"Status: {status_text(item)}", width, context)
    if item.reason:
        wrapped_labels(col, f"Why: {item.reason}", width, context)
    op = layout.operator("mocap_gapfill.fill_gap", text="Rigid from Selected", icon='CON_CHILDOF')
    op.method = 'RIGID'
    op.selected_donors = True
    layout.operator("mocap_gapfill.pattern_fill_selected", icon='TRACKING')


class MOCAP_GAPFILL_PT_gaps(GapsPanel, bpy.types.Panel):
    pass


class MOCAP_GAPFILL_PT_gaps_graph(GapsPanel, bpy.types.Panel):
    """The Gaps panel in the Graph Editor's sidebar (Mocap tab): the list beside the curves."""

    bl_space_type = 'GRAPH_EDITOR'


def progress_text(job) -> str:
    if job.total <= 0:
        return "Starting..."
    text = f"{job.done} of {job.total} {running.steps()}"
    left = job.seconds_left()
    return text + (f", about {left:.0f} s left" if left is not None else "")


def draw_progress(layout, job) -> None:
    """A running fill (or prior build): a bar (``UILayout.progress``, in every Blender from 4.2) and
    the Cancel button."""
    col = layout.column(align=True)
    if job.cancelled:
        col.label(text="Stopping... (the gaps done are kept)", icon='CANCEL')
        return
    col.progress(factor=job.fraction, type='BAR', text=progress_text(job))
    row = col.row(align=True)
    row.scale_y = 1.4
    row.operator("mocap_gapfill.cancel_job", text="Cancel (Esc)", icon='CANCEL')


def summary_lines(summary: dict) -> list[tuple[str, str]]:
    """(text, icon) lines of a fill's summary box."""
    lines = [(f"Filled {summary['filled']} of {summary['gaps']} gaps in {summary['seconds']:.1f} s",
              'CHECKMARK' if summary['filled'] == summary['gaps'] else 'INFO')]
    if summary.get("cancelled"):
        lines.append(("Stopped: the gaps done are kept", 'CANCEL'))
    if summary.get("low_confidence"):
        lines.append((f"{summary['low_confidence']} low confidence: check them", 'ERROR'))
    if summary.get("not_filled"):
        partly = f" ({summary['partly']} partly)" if summary.get("partly") else ""
        lines.append((f"{summary['not_filled']} not filled{partly}:", 'CANCEL'))
        lines += [(f"{count}: {reason}", 'BLANK1') for reason, count in json.loads(summary.get("reasons", "[]"))]
    methods = summary.get("methods", {})
    if methods:
        lines.append(("Methods: " + ", ".join(f"{name} {count}" for name, count in methods.items()), 'NONE'))
    return lines


def prop_row(layout, data, name: str, expand: bool = False, factor: float = 0.5) -> None:
    """The property's name in the left half (``factor``), its value in the right: "Min Confidence"
    fits at the default sidebar width (the property-split layout's narrower label column cut it)."""
    split = layout.split(factor=factor, align=True)
    split.label(text=type(data).bl_rna.properties[name].name)
    split.column(align=True).prop(data, name, **({"expand": True} if expand else {"text": ""}))


def draw_folder_line(context, layout) -> None:
    """What the take's folder offers as a prior (the kept line: drawing reads no folder)."""
    line = library.folder_line(str(take_data.active_root(context).get("mocap_source", "")))
    bad = line is not None and line.startswith("no ")
    wrapped_labels(layout, line or "Other takes in this folder: checked at the first fill", list_width(context),
                   context, icon='ERROR' if bad else 'FILE_FOLDER')


class MOCAP_GAPFILL_PT_fill(TakePanel, bpy.types.Panel):
    bl_label = "Fill"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.mocap_gapfill
        col = layout.column(align=True)
        for name in ("method", "scope", "max_gap", "min_confidence"):
            prop_row(col, settings, name)
        prop_row(layout, settings, "prior_source", expand=True, factor=0.3)  # "Other Takes in This Folder" fits
        if settings.prior_source == 'LIBRARY':
            layout.label(text=library.summary(), icon='ASSET_MANAGER')
        elif settings.prior_source == 'FOLDER':
            draw_folder_line(context, layout)
        job = running.job()
        if job is not None:
            draw_progress(layout, job)
        else:
            row = layout.row(align=True)
            row.scale_y = 1.4
            row.operator("mocap_gapfill.fill_gaps", icon='MOD_SMOOTH')  # it reads the settings above
        layout.row(align=True).operator("mocap_gapfill.remove_fill", icon='TRASH')
        summary = gap_list.kept_summary(context.scene, take_data.active_root(context))
        if summary is not None and job is None:
            box = layout.box()
            width = list_width(context) - 12
            for text, icon in summary_lines(summary):
                wrapped_labels(box, text, width, context, icon=icon)


def menu_import(self, context):
    self.layout.operator("mocap_gapfill.import_c3d", text="C3D Markers (.c3d)")


def menu_export(self, context):
    self.layout.operator("mocap_gapfill.export_c3d", text="C3D Markers (.c3d)")


class MOCAP_GAPFILL_FH_c3d(bpy.types.FileHandler):
    """A .c3d file dropped onto the 3D Viewport or the Outliner opens Import C3D with its options."""

    bl_idname = "MOCAP_GAPFILL_FH_c3d"
    bl_label = "C3D Markers"
    bl_import_operator = "mocap_gapfill.import_c3d"
    bl_export_operator = "mocap_gapfill.export_c3d"
    bl_file_extensions = ".c3d"

    @classmethod
    def poll_drop(cls, context):
        area = context.area
        if area is None:
            return False
        return area.type == 'VIEW_3D' or (area.type == 'OUTLINER'
                                          and area.spaces.active.display_mode == 'VIEW_LAYER')


classes = (MOCAP_GAPFILL_UL_gaps, MOCAP_GAPFILL_PT_take, MOCAP_GAPFILL_PT_gaps, MOCAP_GAPFILL_PT_gaps_graph,
           MOCAP_GAPFILL_PT_fill, MOCAP_GAPFILL_FH_c3d)

_register, _unregister = bpy.utils.register_classes_factory(classes)


def register() -> None:
    _register()
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister() -> None:
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    _unregister()
