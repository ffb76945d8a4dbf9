"""Moving through the gaps and acting on one row of the gap list.

``jump_to_gap`` moves the playhead to the start of the next or previous gap of the selected markers
(all markers when none is selected) and makes it the list's active row without changing the
selection, so pressing the key again walks on through the same markers. ``fill_gap`` and
``remove_gap_fill`` act on one row: fill it with a chosen method (Rigid Body optionally from the
selected markers as donors), through the same path, reading and job as Fill Gaps, or delete its fill.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty

from ..core.gaps import find_gaps
from ..scene import gap_list, options, take_data
from . import fill as fill_ops
from .gaps import GapRowMixin
from .guard import guarded, no_take_poll
from .long_job import busy_poll


def _list_poll(cls, context) -> bool:
    if not no_take_poll(cls, context):
        return False
    if len(context.scene.mocap_gapfill.gaps) == 0:
        cls.poll_message_set("The take has no gaps")
        return False
    return True


def _selected_labels(context, root) -> set[str]:
    labels = {obj.get(take_data.LABEL) for obj in context.selected_objects if take_data.root_of(obj) == root}
    labels.discard(None)
    return labels


def next_row(rows, frame: int, direction: str, labels: set[str], unfilled_only: bool) -> int | None:
    """Index of the gap row whose start is the nearest after (NEXT) or before (PREVIOUS) ``frame``."""
    chosen = [(row.frame_start, row.marker, i) for i, row in enumerate(rows)
              if (not labels or row.marker in labels) and not (unfilled_only and row.status == 'FILLED')]
    if direction == 'NEXT':
        after = [c for c in chosen if c[0] > frame]
        return min(after)[2] if after else None
    before = [c for c in chosen if c[0] < frame]
    return max(before, key=lambda c: c[0])[2] if before else None


def set_active_row(settings, index: int) -> None:
    """Make ``index`` the active row without the row's select-and-jump side effect."""
    settings.is_refreshing = True
    try:
        settings.gap_index = index
    finally:
        settings.is_refreshing = False


class MOCAP_GAPFILL_OT_jump_to_gap(bpy.types.Operator):
    """Move the playhead to the start of the next or previous gap of the selected markers (all if none)"""

    bl_idname = "mocap_gapfill.jump_to_gap"
    bl_label = "Jump to Gap"
    bl_options = {'REGISTER', 'UNDO'}

    direction: EnumProperty(name="Direction", default='NEXT', items=(
        ('NEXT', "Next", "The first gap starting after the current frame"),
        ('PREVIOUS', "Previous", "The last gap starting before the current frame"),
    ))
    unfilled_only: BoolProperty(name="Unfilled Only", default=True,
                                description="Skip gaps whose every sample is filled")

    poll = classmethod(_list_poll)

    @guarded
    def execute(self, context):
        settings = context.scene.mocap_gapfill
        root = take_data.active_root(context)
        if settings.take != root:
            gap_list.refresh(context.scene, root)
        labels = _selected_labels(context, root)
        index = next_row(settings.gaps, context.scene.frame_current, self.direction, labels, self.unfilled_only)
        if index is None:  # said, not silent: the key seems to do nothing otherwise
            which = "selected markers" if labels else "take"
            self.report({'INFO'}, f"No further {'unfilled ' if self.unfilled_only else ''}gap "
                                  f"{'after' if self.direction == 'NEXT' else 'before'} frame "
                                  f"{context.scene.frame_current} in the {which}")
            return {'FINISHED'}
        set_active_row(settings, index)
        context.scene.frame_set(settings.gaps[index].frame_start)
        return {'FINISHED'}


class MOCAP_GAPFILL_OT_fill_gap(GapRowMixin, fill_ops.FillJobMixin, bpy.types.Operator):
    """Fill this gap only, with the chosen method"""

    bl_idname = "mocap_gapfill.fill_gap"
    bl_label = "Fill This Gap"
    method: EnumProperty(name="Method", items=options.METHOD_ITEMS, options={'SKIP_SAVE'},
                         description="Fill method (default: the Fill panel's)")
    selected_donors: BoolProperty(
        name="Selected Markers as Donors", default=False, options={'SKIP_SAVE'},
        description="Rigid Body: use the selected markers (at least 3 besides this one) as the rigid "
                    "body instead of choosing donors automatically")

    @classmethod
    def poll(cls, context):
        return _list_poll(cls, context) and busy_poll(cls, context)

    def fill_plan(self, context):
        """Fill Gaps' plan for the samples of this row that have no observed key (the samples the
        file marked as calculated are kept as data, as Fill Gaps keeps them)."""
        settings = context.scene.mocap_gapfill
        if not self.properties.is_property_set("method"):
            self.method = settings.method
        index = self.row_index(context)
        if index is None:
            return None
        root = take_data.active_root(context)
        row = settings.gaps[index]
        extra = self._donors(context, root, self.method.lower(), row.marker)
        if isinstance(extra, str):
            self.report({'ERROR'}, extra)
            return None

        def choose(take, generated):
            inside = gap_list.row_gaps(find_gaps(take.missing), row)
            if inside:
                return inside
            gap_list.refresh(context.scene, root)
            return "this gap is no longer in the take (the list was out of date)"

        return fill_ops.plan(context, root, choose, method=self.method, prior_source=settings.prior_source,
                             min_confidence=settings.min_confidence, options=extra, report=self.report)

    def _donors(self, context, root, method: str, marker: str):
        """core.fill options for hand-picked rigid donors of ``marker``'s gap, or why they cannot be used."""
        if not self.selected_donors:
            return {}
        if method != "rigid":
            return "selected markers as donors works with Rigid Body only"
        donors = sorted(_selected_labels(context, root) - {marker})
        if len(donors) < 3:
            return f"select at least 3 donor markers besides the gap's marker ({len(donors)} selected)"
        return {"donor_labels": donors}


class MOCAP_GAPFILL_OT_remove_gap_fill(GapRowMixin, bpy.types.Operator):
    """Delete the fill of this gap only: the one made in Blender, else the one its file came with"""

    bl_idname = "mocap_gapfill.remove_gap_fill"
    bl_label = "Remove This Fill"

    @classmethod
    def poll(cls, context):
        if not _list_poll(cls, context):
            return False
        if not any(row.status != 'UNFILLED' for row in context.scene.mocap_gapfill.gaps):
            cls.poll_message_set("No gap of the list is filled")
            return False
        return True

    @guarded
    def execute(self, context):
        index = self.row_index(context)
        if index is None:
            return {'CANCELLED'}
        settings = context.scene.mocap_gapfill
        if settings.gaps[index].status == 'UNFILLED':
            self.report({'INFO'}, "this gap has no fill")
            return {'CANCELLED'}
        set_active_row(settings, index)
        return fill_ops.remove(context, scope='SELECTED_GAP', report=self.report)


classes = (MOCAP_GAPFILL_OT_jump_to_gap, MOCAP_GAPFILL_OT_fill_gap, MOCAP_GAPFILL_OT_remove_gap_fill)
