"""Operators: thin translation between Blender data (``scene``) and ``core`` (no numerics here)."""
import bpy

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

register, unregister = bpy.utils.register_classes_factory(classes)
