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

_register, _unregister = bpy.utils.register_classes_factory(classes)
_method_import = None  # the background import of the fill methods that register() started


def register() -> None:
    global _method_import
    _register()
    _method_import = METHODS.import_in_background()  # loaded while a take is imported, not on the first Fill


def unregister() -> None:
    # Reload Scripts unregisters, then imports the add-on's modules again: an import still running
    # on the background thread would deadlock with it on the package's module locks.
    if _method_import is not None:
        _method_import.join()
    _unregister()
