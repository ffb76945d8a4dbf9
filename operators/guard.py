"""What every operator shares: no exception reaches the user (a one-line error report instead), the
first line of an error's message, and the poll of the operators that need a take.

Expected problems (bad files, marker sets) are reported by the operators themselves; this catches the
unexpected rest, prints the traceback to the console for a bug report and cancels the operator.
"""
from __future__ import annotations

import functools
import os
import traceback

from ..core.errors import first_line
from ..scene import take_data


def one_line(error: BaseException, path: str | None = None) -> str:
    """The first line of ``error``'s message (its type name when the message is empty), naming the
    file ``path`` when the message does not already."""
    text = first_line(error)
    name = os.path.basename(path) if path else ""
    return f"{name}: {text}" if name and name not in text else text


def print_report(kind: set, message: str) -> None:
    """The ``report`` of the operators' plain functions when none is given: a line on the console."""
    print(f"{next(iter(kind), 'INFO')}: {message}")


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


def no_take_poll(cls, context) -> bool:
    if take_data.active_root(context) is not None:
        return True
    cls.poll_message_set("No take: import a C3D file or select an object of a take")
    return False
