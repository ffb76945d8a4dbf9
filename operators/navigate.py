"""Moving through the gaps and acting on one row of the gap list.

``jump_to_gap`` moves the playhead to the start of the next or previous gap of the selected markers
(all markers when none is selected) and makes it the list's active row without changing the
selection, so pressing the key again walks on through the same markers. ``fill_gap``,
``pattern_fill_selected`` and ``remove_gap_fill`` act on one row: fill it with a chosen method (Rigid
Body or Pattern optionally from the selected markers as donors), through the same path, reading and
job as Fill Gaps, or delete its fill.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty

from ..core.fill import METHODS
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


def next_row(rows, frame: int, direction: str, labels: set[str], unfilled_only: bool, active: int = -1) -> int | None:
    """Index of the gap row after (NEXT) or before (PREVIOUS) the playhead, in the order of start
    frame, then marker. The active row, when it starts at ``frame``, is where the walk stands, so
    gaps that start on one frame are each reached in turn; with no active row a gap starting at
    ``frame`` itself comes next (the take's first frame)."""
    chosen = [(row.frame_start, row.marker, i) for i, row in enumerate(rows)
              if (not labels or row.marker in labels) and not (unfilled_only and row.status == 'FILLED')]
    at = (rows[active].frame_start, rows[active].marker, active) if 0 <= active < len(rows) else None
    if at is not None and at[0] == frame:
        here = at
    else:
        here = (frame, "", -1) if at is None else (frame, "\U0010ffff", len(rows))
    if direction == 'NEXT':
        after = [c for c in chosen if c > here]
        return min(after)[2] if after else None
    before = [c for c in chosen if c < here]
    return max(before)[2] if before else None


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
    # Like Blender's own frame changes: consecutive jumps are one undo step, merged with arrow keys.
    bl_options = {'REGISTER', 'UNDO_GROUPED'}
    bl_undo_group = "Frame Change"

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
        index = next_row(settings.gaps, context.scene.frame_current, self.direction, labels, self.unfilled_only,
                         settings.gap_index)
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
                    "body; Pattern: follow the selected one or two markers; instead of choosing donors "
                    "automatically")

    @classmethod
    def poll(cls, context):
        return _list_poll(cls, context) and busy_poll(cls, context)

    def fill_plan(self, context):
        settings = context.scene.mocap_gapfill
        if not self.properties.is_property_set("method"):
            self.method = settings.method
        index = self.row_index(context)
        if index is None:
            return None
        root = take_data.active_root(context)
        extra = self._donors(context, root, self.method.lower(), settings.gaps[index].marker)
        if isinstance(extra, str):
            self.report({'ERROR'}, extra)
            return None
        return row_fill_plan(context, index, self.method, extra, self.report)

    def _donors(self, context, root, method: str, marker: str):
        """core.fill options for hand-picked donors of ``marker``'s gap, or why they cannot be used."""
        if not self.selected_donors:
            return {}
        if method == "pattern":
            return pattern_donors(context, root, marker)
        if method != "rigid":
            return "selected markers as donors works with Rigid Body and Pattern only"
        donors = sorted(_selected_labels(context, root) - {marker})
        if len(donors) < 3:
            return f"select at least 3 donor markers besides the gap's marker ({len(donors)} selected)"
        return {"donor_labels": donors}


def row_fill_plan(context, index: int, method: str, extra: dict, report):
    """Fill Gaps' plan for the samples of gap-list row ``index`` that have no observed key (the
    samples the file marked as calculated are kept as data, as Fill Gaps keeps them)."""
    settings = context.scene.mocap_gapfill
    root = take_data.active_root(context)
    row = settings.gaps[index]

    def choose(take, generated):
        inside = gap_list.row_gaps(find_gaps(take.missing), row)
        if inside:
            return inside
        gap_list.refresh(context.scene, root)
        return "this gap is no longer in the take (the list was out of date)"

    return fill_ops.plan(context, root, choose, method=method, prior_source=settings.prior_source,
                         min_confidence=settings.min_confidence, options=extra, report=report)


def pattern_donors(context, root, marker: str):
    """core.fill options for a pattern fill of ``marker``'s gap from the selected markers (one or
    two donors), or why they cannot be used."""
    donors = sorted(_selected_labels(context, root) - {marker})
    if not 1 <= len(donors) <= 2:
        return (f"select one or two donor markers besides {marker} ({len(donors)} selected): "
                f"Shift-click them in the viewport or the Outliner")
    return {"donor_labels": donors, "donors": len(donors)}


def donors_missing(root, row, donors) -> list[str]:
    """The donors not seen on every sample of the gap and its border samples (what pattern needs):
    a key that is not a fill of this session (a sample the file calculated counts as seen)."""
    keyed, generated = take_data.key_masks(root)
    labels = take_data.labels(root)
    lo, hi = max(0, row.start - 1), min(keyed.shape[0], row.stop + 1)
    columns = [labels.index(d) for d in donors]
    replaced = generated[lo:hi, columns]
    if replaced.any():  # rare: only then are the file's own calculated samples looked up
        replaced = replaced & ~take_data.file_calculated(root, generated)[lo:hi, columns]
    seen = keyed[lo:hi, columns] & ~replaced
    return [d for d, ok in zip(donors, seen.all(axis=0)) if not ok]


def pattern_unavailable(context) -> str | None:
    """Why Pattern Fill from Selected Markers cannot fill the selected gap now (None: it can)."""
    if "pattern" not in METHODS:
        return "The pattern fill method is not available"
    settings = context.scene.mocap_gapfill
    root = take_data.active_root(context)
    if settings.take != root:
        return "The gap list shows another take: refresh it"
    if not 0 <= settings.gap_index < len(settings.gaps):
        return "Select a gap in the gap list first"
    row = settings.gaps[settings.gap_index]
    donors = pattern_donors(context, root, row.marker)
    if isinstance(donors, str):
        return donors[0].upper() + donors[1:]
    missing = donors_missing(root, row, donors["donor_labels"])
    if missing:
        return (f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} missing in frames "
                f"{row.frame_start}\u2013{row.frame_end} or on the frame either side: choose a donor seen there")
    return None


class MOCAP_GAPFILL_OT_pattern_fill_selected(GapRowMixin, fill_ops.FillJobMixin, bpy.types.Operator):
    """Fill the selected gap with Pattern from the selected markers: the marker follows one or two donors' \
trajectories, the offset to them blended across the gap (GENERATED keys; Remove Fill takes them away)"""

    bl_idname = "mocap_gapfill.pattern_fill_selected"
    bl_label = "Pattern Fill from Selected Markers"

    @classmethod
    def poll(cls, context):
        if not (_list_poll(cls, context) and busy_poll(cls, context)):
            return False
        why = pattern_unavailable(context)
        if why is not None:
            cls.poll_message_set(why)
            return False
        return True

    def fill_plan(self, context):
        index = self.row_index(context)
        if index is None:
            return None
        root = take_data.active_root(context)
        row = context.scene.mocap_gapfill.gaps[index]
        extra = pattern_donors(context, root, row.marker)
        missing = [] if isinstance(extra, str) else donors_missing(root, row, extra["donor_labels"])
        if isinstance(extra, str) or missing:
            self.report({'ERROR'}, extra if isinstance(extra, str) else
                        f"{', '.join(missing)} missing over the gap: choose a donor seen throughout it")
            return None
        return row_fill_plan(context, index, 'PATTERN', extra, self.report)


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


classes = (MOCAP_GAPFILL_OT_jump_to_gap, MOCAP_GAPFILL_OT_fill_gap, MOCAP_GAPFILL_OT_pattern_fill_selected,
           MOCAP_GAPFILL_OT_remove_gap_fill)
