"""Mocap Gap Fill core: pure numpy/scipy, no Blender. The data model: docs/design.md#data-model."""
from .errors import C3DError, MarkerSetError
from .take import Take
from .gaps import Gap, GapEvent, find_gaps, group_events, summarise
from .fill import CannotFill, EventFill, FillResult, FillSettings, GapReport, METHODS, fill, register_method
from .c3d_io import read_c3d, write_c3d
from . import methods  # noqa: F401 (imported to register the fill methods)

__all__ = [
    "C3DError", "MarkerSetError", "Take", "Gap", "GapEvent", "find_gaps", "group_events", "summarise",
    "CannotFill", "EventFill", "FillResult", "FillSettings", "GapReport", "METHODS", "fill", "register_method",
    "read_c3d", "write_c3d",
]
