"""File > Import > C3D: parse the file with core, then build the take in the scene."""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..core.c3d_io import read_c3d
from ..core.errors import C3DError, MarkerSetError
from ..scene import gap_list, take_data
from .guard import guarded, one_line


class MOCAP_GAPFILL_OT_import_c3d(bpy.types.Operator, ImportHelper):
    """Import a C3D file: one empty per marker, a key on every observed sample"""

    bl_idname = "mocap_gapfill.import_c3d"
    bl_label = "Import C3D"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    filename_ext = ".c3d"
    filter_glob: StringProperty(default="*.c3d;*.C3D", options={'HIDDEN'})

    scale: FloatProperty(
        name="Scale", default=1.0, min=1e-6, soft_max=100.0,
        description="Multiplier after converting the file's units to metres (1 = true size)",
    )
    set_scene: BoolProperty(
        name="Set Scene Frame Rate and Range", default=True,
        description="Set the scene's fps to the take's rate and its frame range to the take",
    )
    use_file_frames: BoolProperty(
        name="Use File Frame Numbers", default=True,
        description="Key sample i on the file's frame number; off: start at Start Frame",
    )
    start_frame: IntProperty(name="Start Frame", default=1, description="Frame of the first sample")
    marker_size: FloatProperty(name="Marker Size", default=0.02, min=0.0, subtype='DISTANCE',
                               description="Display size of the marker empties")

    @classmethod
    def poll(cls, context):
        if context.mode == 'OBJECT':
            return True
        cls.poll_message_set("Switch to Object Mode to import a take")
        return False

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "scale")
        layout.prop(self, "marker_size")
        layout.prop(self, "set_scene")
        layout.prop(self, "use_file_frames")
        row = layout.row()
        row.enabled = not self.use_file_frames
        row.prop(self, "start_frame")

    @guarded
    def execute(self, context):
        path = self.filepath
        try:
            take = read_c3d(path)
        except (C3DError, MarkerSetError, OSError, ValueError) as error:
            self.report({'ERROR'}, one_line(error, path))
            return {'CANCELLED'}
        if take.n_markers == 0 or take.n_frames == 0:
            self.report({'ERROR'}, f"{os.path.basename(path)}: no marker data to import")
            return {'CANCELLED'}
        name = os.path.splitext(os.path.basename(path))[0]
        start = None if self.use_file_frames else self.start_frame
        root = take_data.build(context, take, name, scale=self.scale, start=start, marker_size=self.marker_size)
        if self.set_scene:
            set_scene_from_take(context.scene, root)
        settings = context.scene.mocap_gapfill
        settings.take = root
        for obj in context.view_layer.objects:
            obj.select_set(False)
        if context.view_layer.objects.get(root.name) is not None:
            context.view_layer.objects.active = root
            root.select_set(True)
        summary = gap_list.refresh(context.scene, root)
        self.report({'INFO'}, f"Imported {name}: {take.n_markers} markers, {take.n_frames} frames at "
                              f"{take.rate:g} Hz, {summary.n_gaps} gaps ({summary.missing_percent:.1f} % missing)")
        return {'FINISHED'}


def set_scene_from_take(scene, root) -> None:
    """Scene fps (fps / fps_base gives fractional rates) and frame range of the take."""
    rate = float(root["mocap_rate"])
    fps = max(1, round(rate))
    scene.render.fps = fps
    scene.render.fps_base = fps / rate
    first = take_data.frame_start(root)
    scene.frame_start = first
    scene.frame_end = first + take_data.n_frames(root) - 1
    scene.frame_current = first


classes = (MOCAP_GAPFILL_OT_import_c3d,)
