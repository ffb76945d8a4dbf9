"""The "Mocap" tab of the 3D Viewport sidebar, the gap list, and the File > Import / Export entries."""
from __future__ import annotations

import os
from dataclasses import dataclass

import bpy
from bpy.props import EnumProperty

from ..scene import library, take_data

PARTS = (
    ('ALL', "All Body Parts", ""),
    ('head', "Head", ""), ('torso', "Torso", ""), ('pelvis', "Pelvis", ""),
    ('left_arm', "Left Arm", ""), ('right_arm', "Right Arm", ""),
    ('left_leg', "Left Leg", ""), ('right_leg', "Right Leg", ""), ('other', "Other", ""),
)


STATUS_ICONS = {'UNFILLED': 'CANCEL', 'PARTIAL': 'ERROR', 'LOW_CONFIDENCE': 'ERROR', 'FILLED': 'CHECKMARK'}
STATUS_ORDER = ('UNFILLED', 'PARTIAL', 'LOW_CONFIDENCE', 'FILLED')  # sort by status: most to do first
STATUS_FILTERS = (
    ('ALL', "All Statuses", "Gaps of any status"),
    ('TODO', "Needs Work", "Unfilled, partly filled and low-confidence gaps"),
    ('UNFILLED', "Unfilled", "No sample of the gap has a key"),
    ('PARTIAL', "Partly Filled", "Some samples of the gap are still missing"),
    ('LOW_CONFIDENCE', "Low Confidence", "Filled, but the fill's mean confidence is low"),
    ('FILLED', "Filled", "Filled with a confident fill (or by the file)"),
)
# Widths in pixels at UI scale 1 (Blender's default UI font: about 7 px per digit or capital).
CHAR_PX = 7
ICON_PX = 22
LIST_MARGIN_PX = 56  # sidebar tab strip, panel padding and the list's own border and scroll bar
WIDE_LIST_PX = 1000.0


@dataclass(frozen=True)
class RowPlan:
    """The columns of a gap-list row at one list width: ``shares`` of the width for the marker, the
    frame range and (when ``seconds``) the length; the rest holds the status icon, its text (when
    ``status_text``) and the row's Fill / Remove buttons (when ``buttons``)."""

    shares: tuple[float, ...]
    seconds: bool
    status_text: bool
    buttons: bool


def row_plan(width: float, digits: int) -> RowPlan:
    """What fits in a row ``width`` pixels wide (UI scale 1) whose frame numbers have up to
    ``digits`` digits: the marker and the whole frame range always, then the row's buttons, the
    length and the status text as room allows (a narrow sidebar shows them below the list)."""
    marker, frames = 5 * CHAR_PX + 6, (2 * digits + 1) * CHAR_PX + 6
    seconds, status, buttons = 6 * CHAR_PX + 6, 14 * CHAR_PX, 2 * ICON_PX
    width = max(float(width), 1.0)
    used = marker + frames + ICON_PX
    show_buttons = used + buttons <= width
    used += buttons * show_buttons
    show_seconds = used + seconds <= width
    used += seconds * show_seconds
    show_status = used + status <= width
    shares = (marker / width, frames / width) + ((seconds / width,) if show_seconds else ())
    if sum(shares) >= 0.95:  # narrower than the columns: keep their proportions
        shares = tuple(share / sum(shares) * 0.8 for share in shares)
    return RowPlan(shares, show_seconds, show_status, show_buttons)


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


_part_items: list = []  # Blender needs the dynamic enum's items kept alive


def part_items(self, context):
    """PARTS plus the learned segments (``segment_<k>``) the current gap list holds."""
    settings = getattr(context.scene, "mocap_gapfill", None) if context is not None else None
    learned = sorted({g.body_part for g in settings.gaps if g.body_part.startswith("segment_")}
                     if settings is not None else (), key=lambda p: int(p.rpartition("_")[2] or 0))
    _part_items[:] = [*PARTS, *((p, p.replace("_", " ").capitalize(), "A rigid segment learned from the take")
                                for p in learned)]
    return _part_items


class MOCAP_GAPFILL_UL_gaps(bpy.types.UIList):
    """Gaps: marker, frames, seconds, status; filter by marker name and body part, sort by column."""

    filter_part: EnumProperty(name="Body Part", items=part_items)
    filter_status: EnumProperty(name="Status", items=STATUS_FILTERS, default='ALL')
    sort_key: EnumProperty(name="Sort By", default='MARKER', items=(
        ('MARKER', "Marker", "Marker name, then start frame"),
        ('START', "Start", "Start frame"),
        ('LENGTH', "Length", "Gap length"),
        ('STATUS', "Status", "Unfilled, partly filled, low confidence, filled"),
    ))

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        plan = row_plan(list_width(context), len(str(max(context.scene.frame_end, item.frame_end))))
        columns = row_columns(layout, plan.shares)
        next(columns).label(text=item.marker)
        next(columns).label(text=f"{item.frame_start}\u2013{item.frame_end}")
        if plan.seconds:
            next(columns).label(text=f"{item.seconds:.2f} s")
        row = next(columns)
        row.alert = item.status == 'LOW_CONFIDENCE'
        row.label(text=short_status(item) if plan.status_text else "", icon=STATUS_ICONS[item.status])
        if not plan.buttons:
            return
        row.operator("mocap_gapfill.fill_gap", text="", icon='MOD_SMOOTH', emboss=False).index = index
        if item.status != 'UNFILLED':
            row.operator("mocap_gapfill.remove_gap_fill", text="", icon='X', emboss=False).index = index

    def draw_filter(self, context, layout):
        row = layout.row(align=True)
        row.prop(self, "filter_name", text="")
        row.prop(self, "use_filter_invert", text="", icon='ARROW_LEFTRIGHT')
        row = layout.row(align=True)
        row.prop(self, "filter_part", text="")
        row.prop(self, "filter_status", text="")
        row.prop(self, "sort_key", text="")
        row.prop(self, "use_filter_sort_reverse", text="", icon='SORT_DESC')

    def filter_items(self, context, data, propname):
        items = getattr(data, propname)
        helper = bpy.types.UI_UL_list
        flags = helper.filter_items_by_name(self.filter_name, self.bitflag_filter_item, items, "marker") \
            if self.filter_name else [self.bitflag_filter_item] * len(items)
        if self.filter_part != 'ALL':
            flags = [f if item.body_part == self.filter_part else 0 for f, item in zip(flags, items)]
        if self.filter_status != 'ALL':
            wanted = set(STATUS_ORDER[:3]) if self.filter_status == 'TODO' else {self.filter_status}
            flags = [f if item.status in wanted else 0 for f, item in zip(flags, items)]
        keys = {
            'MARKER': lambda i: (items[i].marker, items[i].start),
            'START': lambda i: (items[i].start, items[i].marker),
            'LENGTH': lambda i: (-(items[i].stop - items[i].start), items[i].start),
            'STATUS': lambda i: (STATUS_ORDER.index(items[i].status), items[i].start),
        }
        order = sorted(range(len(items)), key=keys[self.sort_key])
        new_order = [0] * len(items)
        for position, index in enumerate(order):
            new_order[index] = position
        return flags, new_order


class MocapPanel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Mocap"


class TakePanel(MocapPanel):
    """A Mocap panel shown only when there is an active take."""

    @classmethod
    def poll(cls, context):
        return take_data.active_root(context) is not None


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
        col = layout.column(align=True)
        col.label(text=os.path.basename(source) or root.name, icon='FILE')
        col.label(text=f"Markers: {len(take_data.labels(root))}")
        col.label(text=f"Frames: {take_data.n_frames(root)} "
                       f"({take_data.frame_start(root)}-{take_data.frame_start(root) + take_data.n_frames(root) - 1})")
        col.label(text=f"Rate: {float(root['mocap_rate']):g} Hz")
        col.label(text=f"Missing: {settings.observed_missing_percent:.1f} % in the file, "
                       f"{settings.missing_percent:.1f} % now")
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
        gaps = settings.gaps
        unfilled = sum(1 for g in gaps if g.status in ('UNFILLED', 'PARTIAL'))
        low = sum(1 for g in gaps if g.status == 'LOW_CONFIDENCE')
        row = layout.row()
        row.label(text=f"{len(gaps)} gaps, {unfilled} unfilled" + (f", {low} low confidence" if low else ""),
                  icon='ERROR' if low else 'NONE')
        row.operator("mocap_gapfill.refresh_gaps", text="", icon='FILE_REFRESH')
        if not gaps:
            layout.label(text="No gaps: every sample has a key", icon='CHECKMARK')
            return
        layout.template_list("MOCAP_GAPFILL_UL_gaps", "", settings, "gaps", settings, "gap_index", rows=6)
        if 0 <= settings.gap_index < len(gaps):
            item = gaps[settings.gap_index]
            col = layout.column(align=True)
            col.label(text=f"{item.marker} ({item.body_part}): frames {item.frame_start}-{item.frame_end}, "
                           f"{item.seconds:.2f} s{', edge gap' if item.edge else ''}")
            col.label(text=f"Status: {status_text(item)}")
            row = layout.row(align=True)
            row.operator("mocap_gapfill.jump_to_gap", text="", icon='TRIA_LEFT').direction = 'PREVIOUS'
            row.operator("mocap_gapfill.jump_to_gap", text="", icon='TRIA_RIGHT').direction = 'NEXT'
            row.operator_menu_enum("mocap_gapfill.fill_gap", "method", text="Fill This Gap With", icon='MOD_SMOOTH')
            op = layout.operator("mocap_gapfill.fill_gap", text="Rigid Body from Selected Markers", icon='CON_CHILDOF')
            op.method = 'RIGID'
            op.selected_donors = True


class MOCAP_GAPFILL_PT_gaps(GapsPanel, bpy.types.Panel):
    pass


class MOCAP_GAPFILL_PT_gaps_graph(GapsPanel, bpy.types.Panel):
    """The Gaps panel in the Graph Editor's sidebar (Mocap tab): the list beside the curves."""

    bl_space_type = 'GRAPH_EDITOR'


class MOCAP_GAPFILL_PT_fill(TakePanel, bpy.types.Panel):
    bl_label = "Fill"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.mocap_gapfill
        col = layout.column()
        col.use_property_split = True
        col.prop(settings, "method")
        col.prop(settings, "scope")
        col.prop(settings, "max_gap")
        col.prop(settings, "min_confidence")
        col.prop(settings, "prior_source", expand=True)
        if settings.prior_source == 'LIBRARY':
            layout.label(text=library.summary(), icon='ASSET_MANAGER')
        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator("mocap_gapfill.fill_gaps", icon='MOD_SMOOTH')  # it reads the settings above
        layout.row(align=True).operator("mocap_gapfill.remove_fill", icon='TRASH')


def menu_import(self, context):
    self.layout.operator("mocap_gapfill.import_c3d", text="C3D Markers (.c3d)")


def menu_export(self, context):
    self.layout.operator("mocap_gapfill.export_c3d", text="C3D Markers (.c3d)")


classes = (MOCAP_GAPFILL_UL_gaps, MOCAP_GAPFILL_PT_take, MOCAP_GAPFILL_PT_gaps, MOCAP_GAPFILL_PT_gaps_graph,
           MOCAP_GAPFILL_PT_fill)

_register, _unregister = bpy.utils.register_classes_factory(classes)


def register() -> None:
    _register()
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister() -> None:
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    _unregister()
