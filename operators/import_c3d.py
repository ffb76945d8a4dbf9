"""File > Import > C3D: parse the file with core, then build the take in the scene."""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..core.c3d_io import read_c3d
from ..core.errors import C3DError, MarkerSetError
from ..scene import gap_list, take_data, transaction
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
    start_frame: IntProperty(name="Start Frame", default=1, min=0, description="Frame of the first sample")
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
        start = take.first_frame if self.use_file_frames else self.start_frame
        problem = take_problem(take, start, self.set_scene)
        if problem:
            self.report({'ERROR'}, f"{os.path.basename(path)}: {problem}")
            return {'CANCELLED'}
        name = os.path.splitext(os.path.basename(path))[0]
        with transaction.unchanged_on_error(context):  # a failure part-way leaves nothing behind
            root = take_data.build(context, take, name, scale=self.scale, start=start, marker_size=self.marker_size)
            if self.set_scene:
                set_scene_from_take(context.scene, root)
            select_only(context, root)
            context.scene.mocap_gapfill.take = root
            summary = gap_list.refresh(context.scene, root)
        self.report({'INFO'}, f"Imported {name}: {take.n_markers} markers, {take.n_frames} frames at "
                              f"{take.rate:g} Hz, {summary.n_gaps} gaps ({summary.missing_percent:.1f} % missing)")
        return {'FINISHED'}


def take_problem(take, start: int, set_scene: bool) -> str | None:
    """Why ``take`` cannot become keys from frame ``start`` (and the scene's range), or None."""
    if take.n_markers == 0 or take.n_frames == 0:
        return "no marker data to import"
    scene = bpy.types.Scene.bl_rna.properties
    lowest, highest = scene["frame_start"].hard_min, scene["frame_end"].hard_max
    last = start + take.n_frames - 1
    if start < lowest or last > highest:
        return (f"frames {start}-{last} are outside Blender's frame range ({lowest}-{highest}); "
                "untick Use File Frame Numbers and choose a Start Frame")
    if set_scene and not 0 < take.rate <= bpy.types.RenderSettings.bl_rna.properties["fps"].hard_max:
        return f"rate {take.rate:g} Hz cannot be a scene frame rate; untick Set Scene Frame Rate and Range"
    return None


def select_only(context, obj) -> None:
    view_layer = context.view_layer
    for other in view_layer.objects:
        other.select_set(False)
    if view_layer.objects.get(obj.name) is not None:
        view_layer.objects.active = obj
        obj.select_set(True)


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
