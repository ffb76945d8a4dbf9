"""Operators: thin translation between Blender data and ``core`` (no numerics here)."""
import bpy

from . import export_c3d, fill, gap_list, import_c3d, prior

classes = (
    *import_c3d.classes,
    *export_c3d.classes,
    *gap_list.classes,
    *fill.classes,
    *prior.classes,
)

register, unregister = bpy.utils.register_classes_factory(classes)
