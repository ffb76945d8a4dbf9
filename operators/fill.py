"""Fill gaps and remove fills. The operator reads the take from the keys, calls ``core.fill`` once and
writes the filled samples back as GENERATED keys; removing those keys brings the gaps back exactly.

Interactively (``invoke``) the fill runs in a worker thread (``core`` is pure numpy, it touches no
Blender data) while a modal timer shows progress and Esc stops it: ``core.fill``'s progress callback
returns False and the remaining gap events are left unfilled ("cancelled"). Keys are written on the
main thread when the worker has finished. ``execute`` (scripts, background mode) runs straight through.
"""
from __future__ import annotations

import threading
import time

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty

from ..core.fill import METHODS, fill as core_fill
from ..core.errors import C3DError, MarkerSetError
from ..core.gaps import find_gaps
from . import gap_list, prior as prior_ops, take_data
from .guard import guarded

# Menu order; a method appears only when core has registered it.
METHOD_ORDER = (
    ("auto", "Auto", "Per gap event, the method expected to be best (validated on nearby data)"),
    ("datadriven", "Data-driven", "Prior database of poses, k nearest neighbours, energy minimisation"),
    ("rigid", "Rigid Body", "Rigid-body fit of visible markers of the same segment"),
    ("pca", "PCA", "Marker inter-correlation (PCA) within the take"),
    ("spline", "Spline", "Spline through the valid data either side"),
    ("linear", "Linear", "Straight line across the gap"),
)
_items_cache: list = []

SCOPES = (
    ('ALL', "All Gaps", "Every gap of the take"),
    ('SELECTED_GAP', "Selected Gap", "The gap selected in the gap list"),
    ('SELECTED_MARKERS', "Selected Markers", "Every gap of the selected markers"),
)
PRIOR_SOURCES = (
    ('TAKE', "This Take", "The take's own complete frames are the prior (no library needed)"),
    ('LIBRARY', "Library + This Take", "The prior library cache (Preferences) plus this take's complete frames"),
)


def method_items(self=None, context=None):
    """Enum items for the methods core has registered (Blender needs the list kept alive)."""
    items = [(name.upper(), label, text, index)
             for index, (name, label, text) in enumerate(METHOD_ORDER) if name in METHODS]
    _items_cache[:] = items or [('NONE', "None", "No fill method is available", 99)]
    return _items_cache


def scope_gaps(context, root, gaps, scope: str, labels: list[str]):
    """The gaps of ``gaps`` that ``scope`` selects, or a string saying why there are none."""
    if scope == 'ALL':
        return list(gaps)
    if scope == 'SELECTED_GAP':
        settings = context.scene.mocap_gapfill
        if not 0 <= settings.gap_index < len(settings.gaps):
            return "no gap selected in the gap list"
        item = settings.gaps[settings.gap_index]
        chosen = [g for g in gaps if labels[g.marker] == item.marker and g.start == item.start and g.stop == item.stop]
        return chosen or "the selected gap is no longer in the take (refresh the gap list)"
    selected = {obj.get(take_data.LABEL) for obj in context.selected_objects if take_data.root_of(obj) == root}
    selected.discard(None)
    if not selected:
        return "no markers of the take are selected"
    return [g for g in gaps if labels[g.marker] in selected]


class FillJob:
    """One ``core.fill`` call that can run in a thread and be cancelled between gap events."""

    def __init__(self, take, gaps, method, prior, max_gap):
        self.args = (take, gaps, method, prior, max_gap)
        self.done = 0
        self.total = max(1, len(gaps))
        self.cancelled = False
        self.result = None
        self.error: Exception | None = None
        self.seconds = 0.0
        self._thread: threading.Thread | None = None

    def progress(self, done: int, total: int) -> bool:
        self.done, self.total = done, max(1, total)
        return not self.cancelled

    def run(self) -> None:
        take, gaps, method, prior, max_gap = self.args
        began = time.perf_counter()
        try:
            self.result = core_fill(take, gaps, method=method, prior=prior, max_gap=max_gap,
                                         progress=self.progress)
        except Exception as error:  # reported by the operator, never raised into Blender's UI
            self.error = error
        self.seconds = time.perf_counter() - began

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="mocap_gapfill fill", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


class MOCAP_GAPFILL_OT_fill_gaps(bpy.types.Operator):
    """Fill the take's gaps; the filled samples become GENERATED keys"""

    bl_idname = "mocap_gapfill.fill_gaps"
    bl_label = "Fill Gaps"
    bl_options = {'REGISTER', 'UNDO'}

    method: EnumProperty(name="Method", items=method_items, description="Fill method")
    scope: EnumProperty(name="Scope", items=SCOPES, default='ALL', description="Which gaps to fill")
    max_gap: FloatProperty(name="Max Gap", default=0.0, min=0.0, soft_max=10.0, unit='TIME_ABSOLUTE',
                           description="Leave gaps longer than this many seconds unfilled (0: no limit)")
    prior_source: EnumProperty(name="Prior", items=PRIOR_SOURCES, default='TAKE',
                               description="Poses the data-driven method searches")

    _job: FillJob | None = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return take_data.active_root(context) is not None

    # -- the three steps: prepare (main thread), core.fill (any thread), write back (main thread) --

    def _prepare(self, context):
        root = take_data.active_root(context)
        if root is None:
            self.report({'ERROR'}, "no take: import a C3D file first")
            return None
        method = self.method.lower()
        if method not in METHODS:
            self.report({'ERROR'}, f"fill method {self.method!r} is not available")
            return None
        try:
            take, generated = take_data.read(root, include_generated=False)
        except take_data.SceneTakeError as error:
            self.report({'ERROR'}, str(error))
            return None
        unfilled = take.missing & ~generated  # no key at all
        # Gaps of the observed take that still have an unkeyed sample; a fully filled gap is kept.
        candidates = [g for g in find_gaps(take.missing) if unfilled[g.start:g.stop, g.marker].any()]
        gaps = scope_gaps(context, root, candidates, self.scope, take.labels)
        if isinstance(gaps, str):
            self.report({'ERROR'}, gaps)
            return None
        if not gaps:
            self.report({'INFO'}, "no unfilled gaps in scope")
            return root, take, [], None
        try:
            prior = prior_ops.prior_for_fill(context, take, self.prior_source, method)
        except (C3DError, MarkerSetError, OSError, ValueError) as error:
            self.report({'ERROR'}, f"prior: {error}")
            return None
        return root, take, gaps, prior

    def _finish(self, context, root, take, gaps, job: FillJob):
        if job.error is not None:
            error = job.error
            kind = "marker set" if isinstance(error, MarkerSetError) else "fill failed"
            self.report({'ERROR'}, f"{kind}: {str(error).splitlines()[0] if str(error) else type(error).__name__}")
            return {'CANCELLED'}
        result = job.result
        written = write_result(root, take, gaps, result)
        gap_list.refresh(context.scene, root)
        filled = [r for r in result.reports if r.filled]
        not_filled = result.unfilled
        summary = (f"Filled {len(filled)} of {len(result.reports)} gaps ({written} samples) "
                   f"with {self.method.lower()} in {job.seconds:.2f} s")
        if not_filled:
            summary += f"; {len(not_filled)} not filled"
        root["mocap_last_fill"] = {"gaps": len(result.reports), "filled": len(filled), "samples": written,
                                   "seconds": job.seconds, "not_filled": len(not_filled)}
        self.report({'WARNING'} if not_filled else {'INFO'}, summary)
        for report in not_filled[:10]:
            self.report({'WARNING'}, f"{report.marker} frames {take_data.frame_start(root) + report.start}-"
                                     f"{take_data.frame_start(root) + report.stop - 1}: {report.reason}")
        if len(not_filled) > 10:
            self.report({'WARNING'}, f"... and {len(not_filled) - 10} more gaps not filled")
        return {'FINISHED'}

    def _new_job(self, context):
        """(root, take, gaps, job) ready to run, or None when there is nothing to fill (reported)."""
        prepared = self._prepare(context)
        if prepared is None:
            return None
        root, take, gaps, prior = prepared
        if not gaps:
            return None
        return root, take, gaps, FillJob(take, gaps, self.method.lower(), prior, self.max_gap or None)

    @guarded
    def execute(self, context):
        started = self._new_job(context)
        if started is None:
            return {'CANCELLED'}
        root, take, gaps, job = started
        wm = context.window_manager
        interactive = not bpy.app.background and context.window is not None
        if interactive:
            wm.progress_begin(0, 100)
            job_progress = job.progress

            def progress(done, total):
                wm.progress_update(int(100 * done / max(1, total)))
                return job_progress(done, total)

            job.progress = progress
        try:
            job.run()
        finally:
            if interactive:
                wm.progress_end()
        return self._finish(context, root, take, gaps, job)

    @guarded
    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        started = self._new_job(context)
        if started is None:
            return {'CANCELLED'}
        root, take, gaps, self._job = started
        self._state = (root, take, gaps)
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        self._job.start()
        context.workspace.status_text_set("Filling gaps... (Esc to stop)")
        return {'RUNNING_MODAL'}

    @guarded
    def modal(self, context, event):
        job = self._job
        if event.type == 'ESC' and not job.cancelled:
            job.cancelled = True  # core.fill stops before its next gap event
            self.report({'INFO'}, "stopping the fill...")
        if event.type != 'TIMER':
            return {'RUNNING_MODAL'} if job.running else {'PASS_THROUGH'}
        context.window_manager.progress_update(int(100 * job.done / job.total))
        if job.running:
            return {'RUNNING_MODAL'}
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        root, take, gaps = self._state
        return self._finish(context, root, take, gaps, job)


def write_result(root, take, gaps, result) -> int:
    """Write ``result``'s filled samples as GENERATED keys, replacing earlier fills of those gaps."""
    labels = take.labels
    records = take_data.fill_records(root)
    reports = {(r.marker, r.start, r.stop): r for r in result.reports}
    written = 0
    objects = take_data.markers(root)
    by_marker: dict[int, list] = {}
    for gap in gaps:
        by_marker.setdefault(gap.marker, []).append(gap)
    for marker, marker_gaps in by_marker.items():
        drop = np.zeros(take.n_frames, dtype=bool)
        for gap in marker_gaps:
            drop[gap.start:gap.stop] = True
        add = result.filled[:, marker] & drop
        if not add.any():
            continue
        written += take_data.rewrite(root, marker, drop, add, result.positions[:, marker], objects[marker])
    for gap in gaps:
        label = labels[gap.marker]
        report = reports.get((label, gap.start, gap.stop))
        key = take_data.gap_key(label, gap.start, gap.stop)
        if report is not None and report.filled:
            confidence = float(np.mean(result.confidence[gap.start:gap.stop, gap.marker]))
            records[key] = {"method": report.method, "confidence": confidence}
        else:
            records.pop(key, None)
    root[take_data.FILLS] = records
    take_data.tag_update(root)
    return written


class MOCAP_GAPFILL_OT_remove_fill(bpy.types.Operator):
    """Delete the GENERATED keys of a fill, so the gaps come back exactly as before"""

    bl_idname = "mocap_gapfill.remove_fill"
    bl_label = "Remove Fill"
    bl_options = {'REGISTER', 'UNDO'}

    scope: EnumProperty(name="Scope", items=SCOPES, default='ALL', description="Which gaps to unfill")

    @classmethod
    def poll(cls, context):
        return take_data.active_root(context) is not None

    @guarded
    def execute(self, context):
        root = take_data.active_root(context)
        try:
            gaps, keyed, generated = gap_list.observed_gaps(root)
            labels = take_data.labels(root)
        except (take_data.SceneTakeError, KeyError) as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        gaps = [g for g in gaps if generated[g.start:g.stop, g.marker].any()]
        chosen = scope_gaps(context, root, gaps, self.scope, labels)
        if isinstance(chosen, str):
            self.report({'ERROR'}, chosen)
            return {'CANCELLED'}
        records = take_data.fill_records(root)
        by_marker: dict[int, np.ndarray] = {}
        for gap in chosen:
            drop = by_marker.setdefault(gap.marker, np.zeros(len(keyed), dtype=bool))
            drop[gap.start:gap.stop] = True
            records.pop(take_data.gap_key(labels[gap.marker], gap.start, gap.stop), None)
        removed = 0
        objects = take_data.markers(root)
        for marker, drop in by_marker.items():
            removed += int((generated[:, marker] & drop).sum())
            take_data.rewrite(root, marker, drop, obj=objects[marker])
        root[take_data.FILLS] = records
        take_data.tag_update(root)
        gap_list.refresh(context.scene, root)
        self.report({'INFO'}, f"Removed the fill of {len(chosen)} gaps ({removed} samples)")
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_fill_gaps, MOCAP_GAPFILL_OT_remove_fill)
