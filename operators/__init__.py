"""Operators: thin translation between Blender data (``scene``) and ``core`` (no numerics here)."""
import bpy

from ..core.fill import METHODS
from . import export_c3d, fill, gaps, import_c3d, long_job, navigate, prior

classes = (
    *import_c3d.classes,
    *export_c3d.classes,
    *gaps.classes,
    *fill.classes,
    *navigate.classes,
    *prior.classes,
    *long_job.classes,
)

_register, unregister = bpy.utils.register_classes_factory(classes)


def register() -> None:
    _register()
    METHODS.import_in_background()  # loaded while a take is imported, not on the first Fill
