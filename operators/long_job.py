"""One way to run long work from an operator (Fill Gaps, Build Prior), after ``bl_pkg``'s ``_ExtCmdMixIn``.

The work is a function of pure data (``core`` touches no Blender data), so interactively (``invoke``
with a window) it runs in a worker thread while a modal timer shows progress and Esc asks it to stop;
``execute`` (scripts, background mode, the redo panel) runs it straight through. Blender data is only
read before (``job_start``) and written after (``job_finish``), on the main thread.

While a job runs in the window it is ``scene.running.job()`` (one at a time: the operators' polls refuse a
second): the panels draw its progress and a Cancel button from it, each progress step redraws the
sidebars (a timer-driven job has no input event that would), and mouse events over a sidebar pass
through so that button can be pressed; other input waits until the job ends.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

import bpy

from ..core.progress import ConsoleProgress
from ..scene import redraw, running
from .guard import guarded


class Job:
    """``work(progress)`` run once, in this thread or a worker; ``progress(done, total)`` returns False
    once the job is cancelled, so work that checks it stops early."""

    def __init__(self, work: Callable[[Callable[[int, int], bool]], object], name: str = "mocap_gapfill job"):
        self.work = work
        self.name = name
        self.done = 0
        self.total = 0  # 0: the work reports no steps (an indeterminate busy indicator)
        self.cancelled = False
        self.cancelled_at: float | None = None  # perf_counter time of the request to stop
        self.result = None
        self.error: Exception | None = None
        self.seconds = 0.0
        self.began = time.perf_counter()
        self._thread: threading.Thread | None = None

    def cancel(self) -> None:
        """Ask the work to stop at its next progress check (what is done by then is kept)."""
        if not self.cancelled:
            self.cancelled, self.cancelled_at = True, time.perf_counter()

    def progress(self, done: int, total: int) -> bool:
        self.done, self.total = done, total
        return not self.cancelled

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 0.0

    def seconds_left(self) -> float | None:
        """An estimate of the time the rest takes, from the pace so far (None before the first step)."""
        if not 0 < self.done < self.total:
            return None
        elapsed = time.perf_counter() - self.began
        return elapsed * (self.total - self.done) / self.done

    def run(self) -> None:
        self.began = time.perf_counter()
        try:
            self.result = self.work(lambda done, total: self.progress(done, total))
        except Exception as error:  # reported by the operator, never raised into Blender's UI
            self.error = error
        self.seconds = time.perf_counter() - self.began

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


def busy_poll(cls, context) -> bool:
    """False (and why) while a job runs in the window: its result would be written over a changed take."""
    if running.job() is not None:
        cls.poll_message_set(f"{running.label()} is running: wait, or press Esc to stop it")
        return False
    return True


STOP_WAIT = 0.5  # seconds the window waits for the step in progress after Esc (a gap event: ~10-150 ms)
REDRAW_INTERVAL = 0.25  # seconds: the sidebars show a job's progress at most this often (drawing holds the GIL)
MOUSE_EVENTS = {'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE', 'LEFTMOUSE', 'WHEELUPMOUSE', 'WHEELDOWNMOUSE',
                'TRACKPADPAN', 'TRACKPADZOOM'}


def over_sidebar(context, event) -> bool:
    """Whether ``event`` is a mouse event over a sidebar (the Mocap panels and their Cancel button)."""
    if event.type not in MOUSE_EVENTS or context.window is None:
        return False
    x, y = event.mouse_x, event.mouse_y
    return any(region.type == 'UI' and region.x <= x < region.x + region.width
               and region.y <= y < region.y + region.height
               for area in context.window.screen.areas for region in area.regions)


class LongJobMixin:
    """``execute`` / ``invoke`` / ``modal`` / ``cancel`` for an operator whose work is a ``Job``.

    Subclasses define ``job_start(context) -> Job | None`` (None: nothing to do, already reported) and
    ``job_finish(context, job) -> set`` (report and write the result; ``job.error`` set on failure).
    ``job_status`` is the status-bar text while the job runs.
    """

    job_status = "Working... (Esc to stop)"
    job_steps = "steps"       # what progress counts, for the console lines
    timer_interval = 0.05  # how soon the end of the work is written and shown
    console_interval = 2.0    # seconds between progress lines in background mode (scripts, batch)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        for name in ("job_start", "job_finish"):
            if getattr(cls, name) is getattr(LongJobMixin, name):
                raise TypeError(f"{cls.__name__} must define {name}")

    def job_start(self, context) -> Job | None:
        raise NotImplementedError

    def job_finish(self, context, job: Job) -> set:
        raise NotImplementedError

    @guarded
    def execute(self, context):
        job = self.job_start(context)
        if job is None:
            return {'CANCELLED'}
        wm = context.window_manager
        interactive = not bpy.app.background and context.window is not None
        if interactive:  # a blocking run with a window (the redo panel): the cursor shows progress
            wm.progress_begin(0, 100)
            report = job.progress

            def progress(done, total):
                wm.progress_update(int(100 * done / total) if total > 0 else 0)
                return report(done, total)

            job.progress = progress
        elif bpy.app.background:
            job.progress = ConsoleProgress(job.progress, self.bl_label, self.job_steps, self.console_interval)
        try:
            job.run()
        finally:
            if interactive:
                wm.progress_end()
        return self.job_finish(context, job)

    @guarded
    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self.job_start(context)
        if job is None:
            return {'CANCELLED'}
        self._job = job
        self._shown = -1
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(self.timer_interval, window=context.window)
        wm.modal_handler_add(self)
        running.start(job, self.bl_label, self.job_steps)
        job.start()
        context.workspace.status_text_set(self.job_status)
        redraw.tag_sidebars()
        return {'RUNNING_MODAL'}

    @guarded
    def modal(self, context, event):
        job = self._job
        try:
            if event.type == 'ESC' and event.value == 'PRESS':
                job.cancel()
            if job.cancelled and job.running:
                self._wait_for_stop(job)
            if job.running:
                return self._while_running(context, event, job)
        except Exception:
            self._end_modal(context)
            raise
        self._end_modal(context)
        return self.job_finish(context, job)

    def _wait_for_stop(self, job: Job) -> None:
        """After Esc or Cancel, once: wait here for the step in progress to end, so the result is
        written in this call rather than one timer step and one redraw later; say so if it takes longer."""
        if getattr(self, "_waited_for_stop", False):
            return
        self._waited_for_stop = True
        job.wait(STOP_WAIT)
        if job.running:
            self.report({'INFO'}, f"stopping {self.bl_label}...")
            redraw.tag_sidebars()

    def _while_running(self, context, event, job: Job) -> set:
        """Mouse events over a sidebar pass (its Cancel button); a timer step shows the progress."""
        if event.type != 'TIMER':
            return {'PASS_THROUGH'} if over_sidebar(context, event) else {'RUNNING_MODAL'}
        context.window_manager.progress_update(int(100 * job.fraction))
        now = time.perf_counter()
        if job.done != getattr(self, "_shown", -1) and now - getattr(self, "_drawn", 0.0) >= REDRAW_INTERVAL:
            self._shown, self._drawn = job.done, now  # a progress step: the bar and the panels' counts
            redraw.tag_sidebars()
        return {'RUNNING_MODAL'}

    def cancel(self, context):
        """Blender ends the modal operator (file load, window closed): stop the work, drop its result."""
        job = getattr(self, "_job", None)
        if job is None:
            return
        job.cancel()
        self._end_modal(context)
        job.wait(5.0)

    def _end_modal(self, context) -> None:
        timer = getattr(self, "_timer", None)
        if timer is None:
            return
        self._timer = None
        running.end()
        wm = context.window_manager
        wm.event_timer_remove(timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        redraw.tag_sidebars()


class MOCAP_GAPFILL_OT_cancel_job(bpy.types.Operator):
    """Stop the running fill (or prior build); what is done so far is kept"""

    bl_idname = "mocap_gapfill.cancel_job"
    bl_label = "Cancel"
    bl_options = {'INTERNAL'}

    @classmethod
    def poll(cls, context):
        job = running.job()
        if job is None or job.cancelled:
            cls.poll_message_set("Nothing is running" if job is None else "Stopping...")
            return False
        return True

    def execute(self, context):
        job = running.job()
        if job is not None:
            job.cancel()
            self.report({'INFO'}, f"stopping {running.label()}...")
            redraw.tag_sidebars()
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_cancel_job,)
