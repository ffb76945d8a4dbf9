"""Operators never let an exception reach the user: a one-line error report instead.

Expected problems (bad files, marker sets) are reported by the operators themselves; this catches the
unexpected rest, prints the traceback to the console for a bug report and cancels the operator.
"""
from __future__ import annotations

import functools
import traceback


def one_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def guarded(method):
    """Wrap ``execute(self, context)`` or ``invoke`` / ``modal(self, context, event)``; Blender checks
    the argument count of these functions, so the wrapper spells them out."""

    def fail(self, error):
        traceback.print_exc()  # the last line of defence; the console gets the traceback
        self.report({'ERROR'}, f"{self.bl_label} failed: {one_line(error)}")
        return {'CANCELLED'}

    if method.__code__.co_argcount == 2:
        @functools.wraps(method)
        def wrapper(self, context):
            try:
                return method(self, context)
            except Exception as error:
                return fail(self, error)
    else:
        @functools.wraps(method)
        def wrapper(self, context, event):
            try:
                return method(self, context, event)
            except Exception as error:
                return fail(self, error)
    return wrapper
