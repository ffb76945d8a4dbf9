"""File > Export > C3D: the take back from the keys, written by core with the source file as template."""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..core.c3d_io import read_c3d_file, write_c3d
from ..core.errors import C3DError
from ..core.take import restore_exact
from ..scene import marking, take_data
from .guard import guarded, no_take_poll, one_line, print_report


class MOCAP_GAPFILL_OT_export_c3d(bpy.types.Operator, ExportHelper):
    """Export the take to C3D: observed and filled samples as data, still-missing samples as invalid"""

    bl_idname = "mocap_gapfill.export_c3d"
    bl_label = "Export C3D"
    bl_options = {'REGISTER'}

    filename_ext = ".c3d"
    filter_glob: StringProperty(default="*.c3d;*.C3D", options={'HIDDEN'})
    overwrite_source: BoolProperty(
        name="Allow Overwriting the Source File", default=False,
        description="Let the export replace the C3D file the take was imported from",
    )

    poll = classmethod(no_take_poll)

    @guarded
    def invoke(self, context, event):
        root = take_data.active_root(context)
        source = str(root.get("mocap_source", "")) if root is not None else ""
        if source and not self.filepath:
            stem, _ = os.path.splitext(source)
            self.filepath = stem + "_filled.c3d"  # a new file by default, next to the source
        return super().invoke(context, event)

    @guarded
    def execute(self, context):
        return save(context, bpy.path.abspath(self.filepath), report=self.report,
                    **self.as_keywords(ignore=("filter_glob", "check_existing", "filepath")))



def save(context, filepath, *, report=print_report, overwrite_source: bool = False) -> set:
    """Write the active take to ``filepath`` (what Export C3D does): observed and filled samples as
    data, still-missing samples as invalid, the source file as the template. The take's source file
    is replaced only with ``overwrite_source``; any other existing file is replaced."""
    root = take_data.active_root(context)
    path = os.fspath(filepath)
    if root is None:
        report({'ERROR'}, "no take to export")
        return {'CANCELLED'}
    try:
        take, generated = take_data.read(root, include_generated=True)
    except take_data.SceneTakeError as error:
        report({'ERROR'}, str(error))
        return {'CANCELLED'}
    source = take.source_path
    if source and not os.path.isfile(source):
        report({'ERROR'}, f"{os.path.basename(path)}: the source file {source} (the template) is missing")
        return {'CANCELLED'}
    is_source = bool(source) and os.path.exists(path) and os.path.samefile(path, source)
    if is_source and not overwrite_source:
        report({'ERROR'}, f"{os.path.basename(path)} is the take's source file; choose another name "
                          "or enable Allow Overwriting the Source File")
        return {'CANCELLED'}
    try:
        template = None
        if source:  # unedited observed keys get the file's exact values back (keys are float32)
            original, template = read_c3d_file(source)  # parsed once: also the writer's template
            if original.labels == take.labels and original.n_frames == take.n_frames:
                take.positions = restore_exact(take.positions, original.positions, take_data.unit(root))
        # filled samples: residual 0, ranges in the add-on's parameter group
        take.filled = marking.filled_ranges(root, take, generated)
        # ExportHelper already asked before replacing another existing file.
        write_c3d(take, path, overwrite=True, template=template)
    except (C3DError, OSError, ValueError) as error:
        report({'ERROR'}, one_line(error, path))
        return {'CANCELLED'}
    missing = int(take.missing.sum())
    report({'INFO'}, f"Exported {os.path.basename(path)}: {take.n_markers} markers, {take.n_frames} frames, "
                     f"{int(generated.sum())} filled and {missing} missing samples")
    return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_export_c3d,)
