"""Scene settings of the panel: the active take, its gap list and the Fill box's options."""
from __future__ import annotations

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from ..scene import gap_list, library, options, take_data

STATUS = (
    ('UNFILLED', "Unfilled", "No key on these samples"),
    ('PARTIAL', "Partly Filled", "Some samples of the gap carry GENERATED keys, the rest are still missing"),
    ('LOW_CONFIDENCE', "Low Confidence", "Every sample carries a GENERATED key, but the fill's mean confidence "
                                         "is low: check it"),
    ('FILLED', "Filled", "Every sample carries a GENERATED key"),
)

PARTS = (
    ('ALL', "All Parts", "Gaps of every body part"),
    ('head', "Head", ""), ('torso', "Torso", ""), ('pelvis', "Pelvis", ""),
    ('left_arm', "Left Arm", ""), ('right_arm', "Right Arm", ""),
    ('left_leg', "Left Leg", ""), ('right_leg', "Right Leg", ""), ('other', "Other", ""),
)


STATUS_FILTERS = (
    ('ALL', "Any Status", "Gaps of any status"),
    ('TODO', "Needs Work", "Unfilled, partly filled and low-confidence gaps"),
    ('UNFILLED', "Unfilled", "No sample of the gap has a key"),
    ('PARTIAL', "Partly Filled", "Some samples of the gap are still missing"),
    ('LOW_CONFIDENCE', "Low Confidence", "Filled, but the fill's mean confidence is low"),
    ('FILLED', "Filled", "Filled with a confident fill (or by the file)"),
)
SORT_KEYS = (
    ('MARKER', "Marker", "Marker name, then start frame"),
    ('START', "Start", "Start frame"),
    ('LENGTH', "Length", "Gap length"),
    ('STATUS', "Status", "Unfilled, partly filled, low confidence, filled"),
)

_part_items: list = []  # Blender needs the dynamic enum's items kept alive


def _part_items_of(self, context):
    """PARTS plus the learned segments (``segment_<k>``) the current gap list holds."""
    settings = getattr(context.scene, "mocap_gapfill", None) if context is not None else None
    learned = sorted({g.body_part for g in settings.gaps if g.body_part.startswith("segment_")}
                     if settings is not None else (), key=lambda p: int(p.rpartition("_")[2] or 0))
    _part_items[:] = [*PARTS, *((p, p.replace("_", " ").capitalize(), "A rigid segment learned from the take")
                                for p in learned)]
    return _part_items


class MOCAP_GAPFILL_PG_gap(bpy.types.PropertyGroup):
    """One row of the gap list (derived from the keys; rebuilt by Refresh)."""

    marker: StringProperty(name="Marker")
    body_part: StringProperty(name="Body Part")
    marker_index: IntProperty()
    start: IntProperty(description="First missing sample (index into the take)")
    stop: IntProperty(description="One past the last missing sample")
    frame_start: IntProperty(name="Start")
    frame_end: IntProperty(name="End")
    seconds: FloatProperty(name="Seconds", precision=2)
    edge: BoolProperty(name="Edge Gap", description="Touches the first or last sample of the take")
    status: EnumProperty(name="Status", items=STATUS, default='UNFILLED')
    method: StringProperty(name="Method")
    confidence: FloatProperty(name="Confidence", min=0.0, max=1.0, precision=2)
    missing: IntProperty(name="Missing", description="Samples of the gap that still have no key")
    reason: StringProperty(name="Reason", description="Why the last fill left the gap (partly) unfilled, "
                                                      "or why its fill has a low confidence")


def _take_poll(self, obj):
    return take_data.is_root(obj)


def _gap_index_update(self, context):
    if not self.is_refreshing:
        gap_list.select_gap(context, self.gap_index)


def _redraw_viewports(self, context):
    for area in getattr(context.screen, "areas", ()):
        if area.type == 'VIEW_3D':
            area.tag_redraw()


def _prior_source_update(self, context):
    """Choosing the other takes in this folder lists the folder once (the panel shows what it holds)."""
    root = take_data.active_root(context)
    if self.prior_source == 'FOLDER' and root is not None:
        library.refresh_folder(str(root.get("mocap_source", "")))


class MOCAP_GAPFILL_PG_settings(bpy.types.PropertyGroup):
    take: PointerProperty(name="Take", type=bpy.types.Object, poll=_take_poll,
                          description="Root empty of the take the panel shows")
    gaps: CollectionProperty(type=MOCAP_GAPFILL_PG_gap)
    gap_index: IntProperty(name="Gap", default=-1, update=_gap_index_update,
                           description="Selecting a gap selects its marker and moves the playhead to it")
    is_refreshing: BoolProperty(default=False, options={'HIDDEN', 'SKIP_SAVE'})
    list_generation: IntProperty(default=0, options={'HIDDEN', 'SKIP_SAVE'}, description="Counts the list's rebuilds")
    list_stamp: IntProperty(default=0, options={'HIDDEN'},
                            description="A hash of the list's rows and statuses: a fill's summary is shown while it holds")
    # The gap list's filter and sort: kept with the list (not in the list widget), so a new take
    # starts from the whole list and the panel can show them without the widget's hidden options.
    filter_name: StringProperty(name="Filter", options={'TEXTEDIT_UPDATE'},
                                description="Show only the gaps of markers whose name contains this")
    filter_part: EnumProperty(name="Body Part", items=_part_items_of)
    filter_status: EnumProperty(name="Status", items=STATUS_FILTERS, default='ALL')
    sort_key: EnumProperty(name="Sort By", default='MARKER', items=SORT_KEYS)
    sort_reverse: BoolProperty(name="Reverse", default=False, description="Reverse the sort order")
    missing_percent: FloatProperty(name="Missing", subtype='PERCENTAGE', precision=1,
                                   description="Samples without a key (filled samples count as present)")
    observed_missing_percent: FloatProperty(name="Missing in the File", subtype='PERCENTAGE', precision=1,
                                            description="Samples without an observed key")
    # The Fill box; mocap_gapfill.fill_gaps and remove_fill read them for the options they are not given.
    method: EnumProperty(name="Method", items=options.METHOD_ITEMS, description="Fill method")
    scope: EnumProperty(name="Scope", items=options.SCOPES, default='ALL')
    max_gap: FloatProperty(name="Max Gap", default=0.0, min=0.0, soft_max=10.0, unit='TIME_ABSOLUTE',
                           description="Leave gaps longer than this many seconds unfilled (0: no limit)")
    prior_source: EnumProperty(name="Prior", items=options.PRIOR_SOURCES, default='TAKE', update=_prior_source_update)
    min_confidence: FloatProperty(name="Min Confidence", default=0.0, min=0.0, max=1.0, precision=2, step=5,
                                  description="Leave gaps whose fill has a lower mean confidence unfilled "
                                              "(0: fill every gap the method can)")
    # The viewport overlay (ui.overlay) of the selected markers' trajectories.
    show_overlay: BoolProperty(name="Show Fills", default=False, update=_redraw_viewports,
                               description="Draw the selected markers' trajectories around the current frame: "
                                           "observed white, filled in the method's colour, low confidence red, "
                                           "unfilled gaps dashed magenta")
    overlay_window: IntProperty(name="Frames Around", default=60, min=1, soft_max=1000, update=_redraw_viewports,
                                description="How many frames before and after the current one the overlay draws")


classes = (MOCAP_GAPFILL_PG_gap, MOCAP_GAPFILL_PG_settings)

_register, _unregister = bpy.utils.register_classes_factory(classes)


def register() -> None:
    _register()
    bpy.types.Scene.mocap_gapfill = PointerProperty(type=MOCAP_GAPFILL_PG_settings)


def unregister() -> None:
    del bpy.types.Scene.mocap_gapfill
    _unregister()
