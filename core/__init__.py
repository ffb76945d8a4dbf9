"""Mocap Gap Fill core: pure numpy/scipy, no Blender. The data model: docs/design.md#data-model.

``import core`` loads the data model only; the fill machinery (``fill``, ``METHODS`` ...) and the C3D
reader and writer are imported the first time one of their names is used, so a command that needs
neither (``info`` reads a file but fills nothing) does not pay for them.
"""
import importlib
import sys
import types

from .errors import C3DError, MarkerSetError
from .take import Take
from .gaps import Gap, GapEvent, find_gaps, group_events, summarise

# Public names imported on first use: name -> the submodule that defines it.
_LAZY = {
    **dict.fromkeys(("CannotFill", "EventFill", "FillResult", "FillSettings", "GapReport", "METHODS", "fill",
                     "register_method"), "fill"),
    **dict.fromkeys(("read_c3d", "write_c3d"), "c3d_io"),
}

__all__ = [
    "C3DError", "MarkerSetError", "Take", "Gap", "GapEvent", "find_gaps", "group_events", "summarise",
    "CannotFill", "EventFill", "FillResult", "FillSettings", "GapReport", "METHODS", "fill", "register_method",
    "read_c3d", "write_c3d",
]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value  # later look-ups find it directly
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


class _Package(types.ModuleType):
    """``core.fill`` is the function ``fill``. Importing the submodule ``core.fill`` (on the first fill,
    or ``from core.fill import ...``) would rebind the package's name ``fill`` to that module; the
    binding is not kept (the module stays in ``sys.modules``), so the name means the function before
    and after, as it did when the package imported everything at once."""

    def __setattr__(self, name: str, value) -> None:
        if name == "fill" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
