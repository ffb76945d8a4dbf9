"""One way to run long work from an operator (Fill Gaps, Build Prior), after ``bl_pkg``'s ``_ExtCmdMixIn``.

The work is a function of pure data (``core`` touches no Blender data), so interactively (``invoke``
with a window) it runs in a worker thread while a modal timer shows progress and Esc asks it to stop;
``execute`` (scripts, background mode, the redo panel) runs it straight through. Blender data is only
read before (``job_start``) and written after (``job_finish``), on the main thread.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

import bpy

from ..core.progress import ConsoleProgress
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
        self.result = None
        self.error: Exception | None = None
        self.seconds = 0.0
        self._thread: threading.Thread | None = None

    def progress(self, done: int, total: int) -> bool:
        self.done, self.total = done, total
        return not self.cancelled

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 0.0

    def run(self) -> None:
        began = time.perf_counter()
        try:
            self.result = self.work(lambda done, total: self.progress(done, total))
        except Exception as error:  # reported by the operator, never raised into Blender's UI
            self.error = error
        self.seconds = time.perf_counter() - began

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


class LongJobMixin:
    """``execute`` / ``invoke`` / ``modal`` / ``cancel`` for an operator whose work is a ``Job``.

    Subclasses define ``job_start(context) -> Job | None`` (None: nothing to do, already reported) and
    ``job_finish(context, job) -> set`` (report and write the result; ``job.error`` set on failure).
    ``job_status`` is the status-bar text while the job runs.
    """

    job_status = "Working... (Esc to stop)"
    job_steps = "steps"       # what progress counts, for the console lines
    timer_interval = 0.1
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
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(self.timer_interval, window=context.window)
        wm.modal_handler_add(self)
        job.start()
        context.workspace.status_text_set(self.job_status)
        return {'RUNNING_MODAL'}

    @guarded
    def modal(self, context, event):
        job = self._job
        try:
            if event.type == 'ESC' and not job.cancelled:
                job.cancelled = True  # the work stops at its next progress check
                self.report({'INFO'}, f"stopping {self.bl_label}...")
            if event.type != 'TIMER':
                return {'RUNNING_MODAL'} if job.running else {'PASS_THROUGH'}
            context.window_manager.progress_update(int(100 * job.fraction))
            if job.running:
                return {'RUNNING_MODAL'}
        except Exception:
            self._end_modal(context)
            raise
        self._end_modal(context)
        return self.job_finish(context, job)

    def cancel(self, context):
        """Blender ends the modal operator (file load, window closed): stop the work, drop its result."""
        job = getattr(self, "_job", None)
        if job is None:
            return
        job.cancelled = True
        self._end_modal(context)
        job.wait(5.0)

    def _end_modal(self, context) -> None:
        timer = getattr(self, "_timer", None)
        if timer is None:
            return
        self._timer = None
        wm = context.window_manager
        wm.event_timer_remove(timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
