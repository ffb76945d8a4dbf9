"""Fill gaps and remove fills. The operator reads the take from the keys, calls ``core.fill`` once and
writes the filled samples back as GENERATED keys; removing those keys brings the gaps back exactly.

The fill is a ``long_job.Job``: interactively it runs in a worker thread (Esc stops it: ``core.fill``'s
progress callback returns False and the remaining gap events are left unfilled, "cancelled"); keys are
written on the main thread when it has finished. Options not given to the operator come from the
scene's Fill settings (the panel), so the panel's button passes none.
"""
from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty

from ..core.errors import C3DError, MarkerSetError
from ..core.fill import METHODS, FillSettings, fill as core_fill
from ..core.gaps import find_gaps
from ..scene import gap_list, library, options, take_data
from . import prior as prior_ops
from .guard import guarded, no_take_poll, one_line
from .long_job import Job, LongJobMixin

# Operator options the scene settings supply.
SETTINGS = ("method", "scope", "max_gap", "prior_source", "min_confidence")


def fill_job(take, gaps, method: str, prior, settings: FillSettings) -> Job:
    """A job running ``core.fill`` once over ``gaps``; cancelling it leaves the rest unfilled."""
    def work(progress):
        return core_fill(take, gaps, method=method, prior=prior, settings=settings, progress=progress)

    return Job(work, name="mocap_gapfill fill")


def fill_settings(context, max_gap: float | None, min_confidence: float) -> FillSettings:
    """``core.fill``'s settings: the Max Gap and Min Confidence of the Fill panel (0: off) and the
    Workers preference."""
    prefs = library.preferences(context)
    return FillSettings(max_gap=max_gap or None, min_confidence=min_confidence or None,
                        workers=prefs.workers if prefs is not None else None)


def take_settings(operator, context, names) -> None:
    """Give ``operator`` the scene's Fill settings for the options the caller did not set."""
    settings = context.scene.mocap_gapfill
    for name in names:
        if not operator.properties.is_property_set(name):
            setattr(operator, name, getattr(settings, name))


class MOCAP_GAPFILL_OT_fill_gaps(bpy.types.Operator, LongJobMixin):
    """Fill the take's gaps; the filled samples become GENERATED keys"""

    bl_idname = "mocap_gapfill.fill_gaps"
    bl_label = "Fill Gaps"
    bl_options = {'REGISTER', 'UNDO'}

    # SKIP_SAVE: an option not given comes from the scene settings, not from the last call.
    method: EnumProperty(name="Method", items=options.METHOD_ITEMS, description="Fill method",
                         options={'SKIP_SAVE'})
    scope: EnumProperty(name="Scope", items=options.SCOPES, default='ALL', description="Which gaps to fill",
                        options={'SKIP_SAVE'})
    max_gap: FloatProperty(name="Max Gap", default=0.0, min=0.0, soft_max=10.0, unit='TIME_ABSOLUTE',
                           description="Leave gaps longer than this many seconds unfilled (0: no limit)",
                           options={'SKIP_SAVE'})
    prior_source: EnumProperty(name="Prior", items=options.PRIOR_SOURCES, default='TAKE',
                               description="Poses the data-driven method searches", options={'SKIP_SAVE'})
    min_confidence: FloatProperty(name="Min Confidence", default=0.0, min=0.0, max=1.0, precision=2,
                                  description="Leave gaps whose fill has a lower mean confidence unfilled "
                                              "(0: off)", options={'SKIP_SAVE'})

    job_status = "Filling gaps... (Esc to stop)"
    job_steps = "gap events"

    poll = classmethod(no_take_poll)

    def _gaps(self, context, root, take, generated):
        """The gaps in scope that still have an unkeyed sample (a fully filled gap is kept), or why none."""
        unfilled = take.missing & ~generated  # no key at all
        candidates = [g for g in find_gaps(take.missing) if unfilled[g.start:g.stop, g.marker].any()]
        return gap_list.scope_gaps(context, root, candidates, self.scope, take.labels)

    def job_start(self, context):
        take_settings(self, context, SETTINGS)
        root = take_data.active_root(context)
        method = self.method.lower()
        if root is None or method not in METHODS:
            self.report({'ERROR'}, "no take: import a C3D file first" if root is None
                        else f"fill method {self.method!r} is not available")
            return None
        try:
            take, generated = take_data.read_for_fill(root)
        except take_data.SceneTakeError as error:
            self.report({'ERROR'}, str(error))
            return None
        take.share_cache()  # read anew for every fill: an unchanged take keeps what earlier fills computed
        gaps = self._gaps(context, root, take, generated)
        if isinstance(gaps, str) or not gaps:
            self.report({'ERROR'} if gaps else {'INFO'}, gaps or "no unfilled gaps in scope")
            return None
        try:
            notes = []
            prior = prior_ops.prior_for_fill(context, take, self.prior_source, method, notes)
            for note in notes:  # a library of another marker set is named, not an error
                self.report({'WARNING'}, note)
        except (C3DError, MarkerSetError, OSError, ValueError) as error:
            self.report({'ERROR'}, f"prior: {one_line(error)}")
            return None
        self._state = (root, take, gaps)
        return fill_job(take, gaps, method, prior, fill_settings(context, self.max_gap, self.min_confidence))

    def job_finish(self, context, job: Job):
        root, take, gaps = self._state
        if job.error is not None:
            kind = "marker set" if isinstance(job.error, MarkerSetError) else "fill failed"
            self.report({'ERROR'}, f"{kind}: {one_line(job.error)}")
            return {'CANCELLED'}
        result = job.result
        written = write_result(root, take, gaps, result)
        gap_list.refresh(context.scene, root)
        filled = [r for r in result.reports if r.filled]
        not_filled = result.unfilled
        low = [r for r in filled if r.low_confidence]
        summary = (f"Filled {len(filled)} of {len(result.reports)} gaps ({written} samples) "
                   f"with {self.method.lower()} in {job.seconds:.2f} s")
        if low:
            summary += f"; {len(low)} low confidence"
        if not_filled:
            summary += f"; {len(not_filled)} not filled"
        root["mocap_last_fill"] = {"gaps": len(result.reports), "filled": len(filled), "samples": written,
                                   "seconds": job.seconds, "not_filled": len(not_filled),
                                   "low_confidence": len(low)}
        self.report({'WARNING'} if not_filled or low else {'INFO'}, summary)
        self._report_unfilled(root, not_filled)
        return {'FINISHED'}

    def _report_unfilled(self, root, not_filled, most: int = 10) -> None:
        first = take_data.frame_start(root)
        for report in not_filled[:most]:
            self.report({'WARNING'}, f"{report.marker} frames {first + report.start}-"
                                     f"{first + report.stop - 1}: {report.reason}")
        if len(not_filled) > most:
            self.report({'WARNING'}, f"... and {len(not_filled) - most} more gaps not filled")


def write_result(root, take, gaps, result) -> int:
    """Write ``result``'s filled samples as GENERATED keys, replacing earlier fills of those gaps.

    The fill records are stored first; should writing the keys fail, the GENERATED keys of these
    gaps are removed again, so no half-written fill stays behind.
    """
    records = fill_records_after(take_data.fill_records(root), take, gaps, result)
    root[take_data.FILLS] = records
    objects = take_data.markers(root)
    written = 0
    touched = []
    try:
        for marker, drop in gap_list.gap_masks(gaps, take.n_frames).items():
            add = result.filled[:, marker] & drop
            if not add.any():
                continue
            touched.append((marker, drop))
            written += take_data.rewrite(root, marker, drop, add, result.positions[:, marker], objects[marker])
    except Exception:
        for marker, drop in touched:
            take_data.rewrite(root, marker, drop, obj=objects[marker])
        root[take_data.FILLS] = {k: v for k, v in records.items() if k not in _gap_keys(gaps)}
        raise
    finally:
        take_data.tag_update(root)
    return written


def _gap_keys(gaps) -> set[str]:
    return {take_data.gap_key(g.marker, g.start, g.stop) for g in gaps}


def fill_records_after(records: dict, take, gaps, result) -> dict:
    """``records`` with those of ``gaps`` replaced by ``result``'s: method, mean confidence of the
    filled samples (core's ``confidence_mean``) and the low-confidence flag of every gap that got
    any (a gap core filled only in part included, so Remove Fill finds its keys), nothing for a gap
    left wholly unfilled."""
    reports = {(r.marker, r.start, r.stop): r for r in result.reports}
    for gap in gaps:
        report = reports.get((take.labels[gap.marker], gap.start, gap.stop))
        key = take_data.gap_key(gap.marker, gap.start, gap.stop)
        filled = result.filled[gap.start:gap.stop, gap.marker]
        if report is not None and filled.any():
            record = {"method": report.method or "?", "low_confidence": bool(report.low_confidence)}
            if "confidence_mean" in report.info:  # core.fill gives it for every gap with a filled sample
                record["confidence"] = float(report.info["confidence_mean"])
            records[key] = record
        else:
            records.pop(key, None)
    return records


class MOCAP_GAPFILL_OT_remove_fill(bpy.types.Operator):
    """Delete the GENERATED keys of a fill, so the gaps come back exactly as before"""

    bl_idname = "mocap_gapfill.remove_fill"
    bl_label = "Remove Fill"
    bl_options = {'REGISTER', 'UNDO'}

    scope: EnumProperty(name="Scope", items=options.SCOPES, default='ALL', description="Which gaps to unfill",
                        options={'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        if not no_take_poll(cls, context):
            return False
        if not take_data.has_fills(take_data.active_root(context)):
            cls.poll_message_set("Nothing is filled in this take")
            return False
        return True

    @guarded
    def execute(self, context):
        take_settings(self, context, ("scope",))
        root = take_data.active_root(context)
        try:
            gaps, keyed, generated = gap_list.observed_gaps(root)
            labels = take_data.labels(root)
        except (take_data.SceneTakeError, KeyError) as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        gaps = [g for g in gaps if generated[g.start:g.stop, g.marker].any()]
        chosen = gap_list.scope_gaps(context, root, gaps, self.scope, labels)
        if isinstance(chosen, str):
            self.report({'ERROR'}, chosen)
            return {'CANCELLED'}
        records = take_data.fill_records(root)
        for gap in chosen:
            records.pop(take_data.gap_key(gap.marker, gap.start, gap.stop), None)
        removed = 0
        objects = take_data.markers(root)
        for marker, drop in gap_list.gap_masks(chosen, len(keyed)).items():
            removed += int((generated[:, marker] & drop).sum())
            take_data.rewrite(root, marker, drop, obj=objects[marker])
        root[take_data.FILLS] = records
        take_data.tag_update(root)
        gap_list.refresh(context.scene, root)
        self.report({'INFO'}, f"Removed the fill of {len(chosen)} gaps ({removed} samples)")
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_fill_gaps, MOCAP_GAPFILL_OT_remove_fill)
