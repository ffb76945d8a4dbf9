"""The gap list's operators: rebuild it from the keys, go to a gap."""
from __future__ import annotations

import bpy
from bpy.props import IntProperty

from ..scene import gap_list, take_data
from .guard import guarded, no_take_poll


class MOCAP_GAPFILL_OT_refresh_gaps(bpy.types.Operator):
    """Rebuild the gap list from the keys of the take (after editing keys by hand)"""

    bl_idname = "mocap_gapfill.refresh_gaps"
    bl_label = "Refresh Gaps"
    bl_options = {'REGISTER'}

    poll = classmethod(no_take_poll)

    @guarded
    def execute(self, context):
        try:
            root = take_data.active_root(context)
            take_data.refresh_visibility(root)  # keys edited by hand: re-derive the missing display
            summary = gap_list.refresh(context.scene, root)
        except take_data.SceneTakeError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        self.report({'INFO'}, f"{summary.n_gaps} gaps, {summary.n_filled} filled")
        return {'FINISHED'}


class GapRowMixin:
    """An operator acting on one row of the gap list: ``index``, -1 for the active row."""

    bl_options = {'REGISTER', 'UNDO'}

    index: IntProperty(name="Row", default=-1, options={'HIDDEN', 'SKIP_SAVE'},
                       description="Row of the gap list (-1: the active row)")

    def row_index(self, context) -> int | None:
        """The row this call acts on; None (and an error report) when there is none."""
        settings = context.scene.mocap_gapfill
        index = settings.gap_index if self.index < 0 else self.index
        if 0 <= index < len(settings.gaps):
            return index
        self.report({'ERROR'}, "no gap row selected")
        return None


class MOCAP_GAPFILL_OT_select_gap(GapRowMixin, bpy.types.Operator):
    """Select a gap's marker and move the playhead to the gap"""

    bl_idname = "mocap_gapfill.select_gap"
    bl_label = "Go to Gap"

    @classmethod
    def poll(cls, context):
        if len(context.scene.mocap_gapfill.gaps) > 0:
            return True
        cls.poll_message_set("The gap list is empty")
        return False

    @classmethod
    def description(cls, context, properties):
        """The row's tooltip: its status, and why the last fill left it unfilled or low confidence."""
        gaps = context.scene.mocap_gapfill.gaps
        if not 0 <= properties.index < len(gaps):
            return cls.__doc__
        item = gaps[properties.index]
        status = type(item).bl_rna.properties["status"].enum_items[item.status].name
        text = f"{item.marker}, frames {item.frame_start}-{item.frame_end}: {status}"
        if item.status == 'PARTIAL':
            text += f" ({item.missing} of {item.stop - item.start} samples missing)"
        return text + (f".\n{item.reason}" if item.reason else ".\nClick: select the marker and go to the gap")

    @guarded
    def execute(self, context):
        index = self.row_index(context)
        if index is None:
            return {'CANCELLED'}
        gap_list.select_gap(context, index)
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_refresh_gaps, MOCAP_GAPFILL_OT_select_gap)
