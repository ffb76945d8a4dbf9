"""Fill gaps and remove fills. One path for every fill button: ``plan`` reads the take from the keys
(``take_data.read_for_fill``) and chooses the gaps, the plan's ``Job`` calls ``core.fill`` once, and
``finish`` writes the filled samples back as GENERATED keys; removing those keys brings the gaps back
exactly.

Fill Gaps (the panel's button, a scope of gaps) and Fill This Gap (one row of the gap list) are both
``long_job`` operators over that path: interactively the fill runs in a worker thread (Esc or the
panel's Cancel stops it: ``core.fill``'s progress callback returns False and the remaining gap events
are left unfilled, "cancelled"; the events done are kept); keys are written on the main thread when it
has finished. ``fill`` and ``remove`` are the same as plain functions with keyword arguments (scripts,
``scripts/batch_fill.py``), after ``io_anim_bvh``'s ``load``. Options not given come from the scene's
Fill settings (the panel), so the panel's button passes none.
"""
from __future__ import annotations

import json
import re
from collections import Counter
from dataclasses import dataclass, field

import bpy
from bpy.props import EnumProperty, FloatProperty

from ..core.errors import C3DError, MarkerSetError
from ..core.fill import LOW_CONFIDENCE, METHODS, FillSettings, fill as core_fill
from ..core.gaps import find_gaps
from ..scene import gap_list, library, options, take_data
from . import prior as prior_ops
from .guard import guarded, no_take_poll, one_line, print_report
from .long_job import Job, LongJobMixin, busy_poll

# Operator options the scene settings supply.
SETTINGS = ("method", "scope", "max_gap", "prior_source", "min_confidence")
MOST_LINES = 10  # per-gap lines of a fill report in the Info log beyond these are counted



@dataclass
class FillPlan:
    """What one fill works on: the take as read for filling, the gaps chosen, the method, its prior
    and settings, and extra ``core.fill`` options (hand-picked donors). ``build_prior`` (the other
    takes in the take's folder) makes the prior inside the job; its answer is kept in ``folder``."""

    root: object
    take: object
    gaps: list
    method: str
    prior: object
    settings: FillSettings
    options: dict = field(default_factory=dict)
    build_prior: object = None
    folder: object = None

    def job(self) -> Job:
        """A job running ``core.fill`` once over the plan's gaps (after building the prior, when it is
        built here); cancelling it leaves the rest unfilled."""
        def work(progress):
            if self.build_prior is not None:
                self.folder = self.build_prior(progress)
                self.prior = self.folder.prior
            return core_fill(self.take, self.gaps, method=self.method, prior=self.prior, settings=self.settings,
                             progress=progress, **self.options)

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


def scope_chooser(context, root, scope: str):
    """``choose(take, generated)`` for Fill Gaps: the gaps in ``scope`` that still have an unkeyed
    sample (a fully filled gap is kept), or why there are none."""
    def choose(take, generated):
        unfilled = take.missing & ~generated  # no key at all
        candidates = [g for g in find_gaps(take.missing) if unfilled[g.start:g.stop, g.marker].any()]
        return gap_list.scope_gaps(context, root, candidates, scope, take.labels)
    return choose


def plan(context, root, choose, *, method: str, prior_source: str = 'TAKE', max_gap: float = 0.0,
         min_confidence: float = 0.0, options: dict | None = None, report=print_report) -> FillPlan | None:
    """The fill of the gaps ``choose(take, generated)`` picks in ``root``'s take (a list, or a string
    saying why there are none); None, the reason reported, when there is nothing to fill."""
    method = method.lower()
    if root is None or method not in METHODS:
        report({'ERROR'}, "no take: import a C3D file first" if root is None
               else f"fill method {method!r} is not available")
        return None
    try:
        take, generated = take_data.read_for_fill(root)
    except take_data.SceneTakeError as error:
        report({'ERROR'}, str(error))
        return None
    take.share_cache()  # read anew for every fill: an unchanged take keeps what earlier fills computed
    gaps = choose(take, generated)
    if isinstance(gaps, str) or not gaps:
        report({'ERROR'} if gaps else {'INFO'}, gaps or "no unfilled gaps in scope")
        return None
    try:
        notes = []
        prior = prior_ops.prior_for_fill(context, take, prior_source, method, notes)
        for note in notes:  # a library of another marker set is named, not an error
            report({'WARNING'}, note)
        build = prior_ops.folder_prior_builder(take, method) if prior_source == 'FOLDER' else None
    except (C3DError, MarkerSetError, OSError, ValueError) as error:
        report({'ERROR'}, f"prior: {one_line(error)}")
        return None
    return FillPlan(root, take, gaps, method, prior, fill_settings(context, max_gap, min_confidence), options or {},
                    build_prior=build)


def reason_kind(reason: str) -> str:
    """A reason without the detail that differs from gap to gap (which samples, the numbers in
    parentheses), to group the gaps by."""
    kind = re.sub(r"^\d+ sample\(s\) from frame \d+ on ", "", reason.split(" (", 1)[0]).strip()
    return kind or "not filled"


def summary_of(result, written: int, method: str, seconds: float, cancelled: bool) -> dict:
    """The counts a fill's summary box and report show: gaps filled, partly filled, low confidence,
    not filled per reason, and the methods that filled them."""
    reports = result.reports
    filled = [r for r in reports if r.filled]
    not_filled = [r for r in reports if not r.filled]
    partly = sum(1 for r in not_filled if result.filled[r.start:r.stop].any())
    return {"gaps": len(reports), "filled": len(filled), "samples": written, "seconds": seconds,
            "not_filled": len(not_filled), "partly": partly, "low_confidence": sum(r.low_confidence for r in filled),
            "method": method, "cancelled": bool(cancelled),
            # JSON: a reason can be longer than an IDProperty name may be
            "reasons": json.dumps(Counter(reason_kind(r.reason) for r in not_filled).most_common()),
            "methods": dict(Counter(r.method or "?" for r in filled).most_common())}


def summary_line(summary: dict) -> str:
    text = (f"Filled {summary['filled']} of {summary['gaps']} gaps ({summary['samples']} samples) "
            f"with {summary['method']} in {summary['seconds']:.2f} s")
    if summary["low_confidence"]:
        text += f"; {summary['low_confidence']} low confidence"
    if summary["not_filled"]:
        text += f"; {summary['not_filled']} not filled"
        text += f" ({summary['partly']} of them partly)" if summary["partly"] else ""
        text += " (stopped)" if summary["cancelled"] else " (reasons in the Fill panel and the Info log)"
    return text


def finish(context, fill_plan: FillPlan, job: Job, report=print_report) -> set:
    """Write ``job``'s result into the take, refresh the gap list, keep the summary for the Fill
    panel and report: the gaps not filled line by line (the Info log), then the summary (the status
    bar); INFO for a complete fill, WARNING when gaps are left or low confidence."""
    source = fill_plan.take.source_path or ""
    if isinstance(job.error, prior_ops.FolderPriorError):
        if isinstance(job.error, prior_ops.FolderPriorStopped):  # asked for, not an error
            report({'WARNING'}, f"{one_line(job.error)}: nothing filled")
        else:
            report({'ERROR'}, f"prior: {library.keep_folder_line(source, one_line(job.error))}")
        return {'CANCELLED'}
    if job.error is not None:
        kind = "marker set" if isinstance(job.error, MarkerSetError) else "fill failed"
        report({'ERROR'}, f"{kind}: {one_line(job.error)}")
        return {'CANCELLED'}
    if fill_plan.folder is not None:
        report({'INFO'}, library.keep_folder_line(source, prior_ops.folder_prior_line(fill_plan.folder)))
    root, result = fill_plan.root, job.result
    written = write_result(root, fill_plan.take, fill_plan.gaps, result)
    summary = summary_of(result, written, fill_plan.method, job.seconds, job.cancelled)
    root[take_data.LAST_FILL] = summary
    gap_list.refresh(context.scene, root)
    gap_list.keep_summary(context.scene, root)  # shown until the next change of the take
    first = take_data.frame_start(root)
    not_filled = [r for r in result.reports if not r.filled]
    for r in not_filled[:MOST_LINES]:
        report({'INFO'}, f"{r.marker} frames {first + r.start}-{first + r.stop - 1}: {r.reason}")
    if len(not_filled) > MOST_LINES:
        report({'INFO'}, f"... and {len(not_filled) - MOST_LINES} more gaps not filled")
    report({'WARNING'} if summary["not_filled"] or summary["low_confidence"] else {'INFO'}, summary_line(summary))
    return {'FINISHED'}


def fill(context, *, method: str = 'AUTO', scope: str = 'ALL', max_gap: float = 0.0, prior_source: str = 'TAKE',
         min_confidence: float = 0.0, report=print_report, progress=None) -> set:
    """Fill the active take's gaps in ``scope`` straight through (what Fill Gaps does), reporting with
    ``report(kind, message)``; ``progress(done, total)`` returning False stops it. ``prior_source``
    is the panel's Prior: 'TAKE', 'LIBRARY' or 'FOLDER' (the other takes in the folder of the take's
    file with its marker set, the take left out; cached beside the library cache)."""
    root = take_data.active_root(context)
    fill_plan = plan(context, root, scope_chooser(context, root, scope), method=method, prior_source=prior_source,
                     max_gap=max_gap, min_confidence=min_confidence, report=report)
    if fill_plan is None:
        return {'CANCELLED'}
    job = fill_plan.job()
    if progress is not None:
        job.progress = lambda done, total: Job.progress(job, done, total) and progress(done, total) is not False
    job.run()
    return finish(context, fill_plan, job, report)


class FillJobMixin(LongJobMixin):
    """A fill operator: ``fill_plan(context)`` gives the plan; the job and its end are common."""

    job_status = "Filling gaps... (Esc to stop)"
    job_steps = "gap events"
    job_kind = "fill"

    def fill_plan(self, context) -> FillPlan | None:
        raise NotImplementedError

    def job_start(self, context):
        self._plan = self.fill_plan(context)
        return None if self._plan is None else self._plan.job()

    def job_finish(self, context, job: Job):
        return finish(context, self._plan, job, self.report)


class MOCAP_GAPFILL_OT_fill_gaps(FillJobMixin, bpy.types.Operator):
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

    @classmethod
    def poll(cls, context):
        return no_take_poll(cls, context) and busy_poll(cls, context)

    def fill_plan(self, context):
        take_settings(self, context, SETTINGS)
        root = take_data.active_root(context)
        return plan(context, root, scope_chooser(context, root, self.scope), method=self.method,
                    prior_source=self.prior_source, max_gap=self.max_gap, min_confidence=self.min_confidence,
                    report=self.report)


def write_result(root, take, gaps, result) -> int:
    """Write ``result``'s filled samples as GENERATED keys, replacing earlier fills of those gaps.

    The fill records are stored first; should writing the keys fail, the GENERATED keys of these
    gaps are removed again, so no half-written fill stays behind.
    """
    records = fill_records_after(take_data.fill_records(root), take, gaps, result)
    root[take_data.FILLS] = records
    root[take_data.REASONS] = reasons_after(take_data.reasons(root), take, gaps, result)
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


def reasons_after(reasons: dict, take, gaps, result) -> dict:
    """``reasons`` (gap key -> why the last fill left it, or part of it, unfilled or low confidence)
    with those of ``gaps`` replaced by ``result``'s."""
    reports = {(r.marker, r.start, r.stop): r for r in result.reports}
    for gap in gaps:
        key = take_data.gap_key(gap.marker, gap.start, gap.stop)
        report = reports.get((take.labels[gap.marker], gap.start, gap.stop))
        reasons.pop(key, None)
        if report is None:
            continue
        if report.reason:
            reasons[key] = report.reason
        elif report.low_confidence:
            info = report.info
            reasons[key] = (f"mean confidence {info.get('confidence_mean', 0.0):.2f} is below "
                            f"{LOW_CONFIDENCE:g}: the fill may be off; check it or try another method")
    return reasons


def remove(context, *, scope: str = 'ALL', report=print_report) -> set:
    """Delete the GENERATED keys of this session's fills of the active take's gaps in ``scope`` (what
    Remove Fill does), so the take is again as it was before those fills.

    The samples the file itself marked as calculated stay (they came with the take, as in
    the tool that made them); the fill of one gap that has only those is deleted when that gap
    is chosen explicitly (scope ``SELECTED_GAP``: the gap list row's Remove This Fill)."""
    root = take_data.active_root(context)
    try:
        gaps, keyed, generated = gap_list.observed_gaps(root)
        labels = take_data.labels(root)
        from_file = take_data.file_calculated(root, generated)
    except (take_data.SceneTakeError, KeyError, TypeError) as error:
        report({'ERROR'}, str(error) if root is not None else "no take: import a C3D file first")
        return {'CANCELLED'}
    chosen = gap_list.scope_gaps(context, root, [g for g in gaps if generated[g.start:g.stop, g.marker].any()],
                                 scope, labels)
    if isinstance(chosen, str):
        report({'ERROR'}, chosen)
        return {'CANCELLED'}
    removable = generated & ~from_file
    own = [g for g in chosen if removable[g.start:g.stop, g.marker].any()]
    if own:
        chosen = own
    elif scope == 'SELECTED_GAP' and chosen:
        removable = generated  # the user asked for this gap's fill and the file made it
    else:
        report({'INFO'}, "nothing filled in this session to remove (the samples the file calculated are kept)")
        return {'CANCELLED'}
    records, reasons = take_data.fill_records(root), take_data.reasons(root)
    for gap in chosen:
        for key in [k for k in records if gap_list.key_in(k, gap)]:
            if removable is generated or not records[key].get("from_file"):
                records.pop(key)
        for key in [k for k in reasons if gap_list.key_in(k, gap)]:
            reasons.pop(key)
    removed = 0
    objects = take_data.markers(root)
    for marker, span in gap_list.gap_masks(chosen, len(keyed)).items():
        drop = span & removable[:, marker]
        removed += int(drop.sum())
        take_data.rewrite(root, marker, drop, obj=objects[marker])
    root[take_data.FILLS] = records
    root[take_data.REASONS] = reasons
    take_data.tag_update(root)
    gap_list.refresh(context.scene, root)
    report({'INFO'}, f"Removed the fill of {len(chosen)} gaps ({removed} samples)")
    return {'FINISHED'}


class MOCAP_GAPFILL_OT_remove_fill(bpy.types.Operator):
    """Delete the GENERATED keys of a fill, so the gaps come back exactly as before"""

    bl_idname = "mocap_gapfill.remove_fill"
    bl_label = "Remove Fill"
    bl_options = {'REGISTER', 'UNDO'}

    scope: EnumProperty(name="Scope", items=options.SCOPES, default='ALL', description="Which gaps to unfill",
                        options={'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        if not (no_take_poll(cls, context) and busy_poll(cls, context)):
            return False
        root = take_data.active_root(context)
        if not take_data.has_fills(root):
            cls.poll_message_set("Nothing to remove: the take has only the fills its file came with "
                                 "(a gap list row's X removes one)" if take_data.has_fills(root, True)
                                 else "Nothing is filled in this take")
            return False
        return True

    @guarded
    def execute(self, context):
        take_settings(self, context, ("scope",))
        return remove(context, report=self.report, **self.as_keywords())


classes = (MOCAP_GAPFILL_OT_fill_gaps, MOCAP_GAPFILL_OT_remove_fill)
