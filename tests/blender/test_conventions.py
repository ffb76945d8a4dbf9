"""The add-on's structure and operator conventions: layers, polls with messages, hidden internal
properties, and the one long-job mixin behind Fill Gaps and Build Prior."""
from __future__ import annotations

import ast
import threading
from types import SimpleNamespace

import bpy
import pytest

from .conftest import ROOT, data_file


def _imports(path) -> set[str]:
    """Relative module names a file imports (``..scene`` -> "scene", ``.guard`` -> "guard")."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            names.add((node.module or "").split(".")[0] or "." * node.level)
    return names


def test_layers_ui_and_operators_build_on_scene():
    for path in sorted((ROOT / "ui").glob("*.py")):
        assert "operators" not in _imports(path), f"{path.name}: ui names operators by bl_idname only"
    for path in sorted((ROOT / "scene").glob("*.py")):
        assert not _imports(path) & {"operators", "ui"}, f"{path.name}: scene is the bottom layer"
        assert "register_class" not in path.read_text(), f"{path.name}: scene registers nothing"


def _poll_message(op) -> str:
    with pytest.raises(RuntimeError) as excinfo:
        op()
    return str(excinfo.value)


def test_operators_say_why_they_are_disabled(scene, addon, prior_dir):
    """Every operator has a poll; a disabled one says why (the greyed button's tooltip)."""
    ops = bpy.ops.mocap_gapfill
    for name in ("fill_gaps", "remove_fill", "export_c3d", "refresh_gaps"):
        assert not getattr(ops, name).poll()
        assert "No take" in _poll_message(getattr(ops, name))
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    prefs.library_folders.clear()
    assert not ops.build_prior.poll() and "library folder" in _poll_message(ops.build_prior)
    assert not ops.library_folder_remove.poll()
    assert ops.import_c3d.poll() and ops.library_folder_add.poll()
    for cls in addon.operators.classes:
        assert callable(getattr(cls, "poll", None)), f"{cls.__name__} has no poll"


def test_remove_fill_is_enabled_only_when_something_is_filled(scene):
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    assert not bpy.ops.mocap_gapfill.remove_fill.poll()
    assert "Nothing is filled" in _poll_message(bpy.ops.mocap_gapfill.remove_fill)
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    assert bpy.ops.mocap_gapfill.remove_fill.poll()
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}
    assert not bpy.ops.mocap_gapfill.remove_fill.poll()


def test_internal_properties_are_hidden(addon):
    for op, name in ((bpy.ops.mocap_gapfill.library_folder_add, "directory"),
                     (bpy.ops.mocap_gapfill.library_folder_remove, "index"),
                     (bpy.ops.mocap_gapfill.select_gap, "index")):
        prop = op.get_rna_type().properties[name]
        assert prop.is_hidden and prop.is_skip_save, (op.idname(), name)


def test_the_long_operators_share_one_job_mixin(addon):
    mixin = addon.operators.long_job.LongJobMixin
    for cls in (addon.operators.fill.MOCAP_GAPFILL_OT_fill_gaps, addon.operators.prior.MOCAP_GAPFILL_OT_build_prior):
        assert issubclass(cls, mixin)
        assert cls.cancel is mixin.cancel and cls.modal is mixin.modal
        assert hasattr(cls.modal, "__wrapped__"), "modal is guarded"


class _WindowManager:
    def __init__(self):
        self.calls = []

    def event_timer_remove(self, timer):
        self.calls.append(("timer_remove", timer))

    def progress_end(self):
        self.calls.append(("progress_end",))

    def progress_update(self, value):
        self.calls.append(("progress_update", value))


def _fake_operator(addon, job, finish=None):
    context = SimpleNamespace(window_manager=_WindowManager(), workspace=None)
    reports = []
    mixin = addon.operators.long_job.LongJobMixin
    op = SimpleNamespace(_job=job, _timer="timer", bl_label="Test Job", report=lambda kind, text: reports.append(text),
                         job_finish=finish or (lambda context, job: {'FINISHED'}))
    op._end_modal = lambda context: mixin._end_modal(op, context)
    op._wait_for_stop = lambda job: mixin._wait_for_stop(op, job)
    op._while_running = lambda context, event, job: mixin._while_running(op, context, event, job)
    return op, context, reports


def _stoppable_job(addon):
    started = threading.Event()

    def work(progress):
        started.set()
        done = 0
        while progress(done, 10**9):
            done += 1
        return done

    job = addon.operators.long_job.Job(work)
    job.start()
    started.wait(5)
    return job


def test_cancel_stops_the_work_and_ends_the_progress_display(addon):
    """Blender calls ``cancel`` when it ends a running modal operator (a file load, a closed window)."""
    job = _stoppable_job(addon)
    op, context, _ = _fake_operator(addon, job)
    addon.operators.long_job.LongJobMixin.cancel(op, context)
    assert not job.running and job.cancelled and job.error is None
    assert ("timer_remove", "timer") in context.window_manager.calls
    assert ("progress_end",) in context.window_manager.calls


def test_esc_ends_the_fill_in_the_same_call_once_the_step_in_progress_ends(addon):
    """The window does not wait a timer step and a redraw after Esc: the modal call that gets the
    key waits for the work's next progress check and writes the result."""
    job = _stoppable_job(addon)
    finished = []
    op, context, reports = _fake_operator(addon, job, finish=lambda context, job: finished.append(job.done) or {'FINISHED'})
    try:
        result = addon.operators.long_job.LongJobMixin.modal(op, context, SimpleNamespace(type='ESC', value='PRESS'))
    finally:
        job.cancel()
        job.wait(5)
    assert result == {'FINISHED'} and finished and job.cancelled and job.error is None
    assert reports == [] and ("timer_remove", "timer") in context.window_manager.calls


def test_an_error_while_finishing_is_one_report_and_ends_the_modal(addon):
    job = addon.operators.long_job.Job(lambda progress: 1)
    job.run()

    def broken(context, job):
        raise ZeroDivisionError("simulated bug")

    op, context, reports = _fake_operator(addon, job, finish=broken)
    event = SimpleNamespace(type='TIMER')
    assert addon.operators.long_job.LongJobMixin.modal(op, context, event) == {'CANCELLED'}
    assert reports == ["Test Job failed: simulated bug"]
    assert ("timer_remove", "timer") in context.window_manager.calls
