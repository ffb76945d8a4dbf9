"""File > Import > C3D: parse the file with core, then build the take in the scene.

Several files at once (the file browser's multi-selection) give one collection per take. The root
empty carries the up-axis mapping as its rotation (``core.axes``: detected, or chosen), so the marker
keys stay in the file's own axes and Export writes them back unchanged.
"""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper
from mathutils import Matrix

from ..core import axes
from ..core.body_parts import body_parts, named_part
from ..core.c3d_io import read_c3d
from ..core.errors import C3DError, MarkerSetError
from ..scene import gap_list, library, marking, take_data, transaction
from .guard import guarded, one_line, print_report


class MOCAP_GAPFILL_OT_import_c3d(bpy.types.Operator, ImportHelper):
    """Import a C3D file: one empty per marker, a key on every observed sample"""

    bl_idname = "mocap_gapfill.import_c3d"
    bl_label = "Import C3D"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    filename_ext = ".c3d"
    filter_glob: StringProperty(default="*.c3d;*.C3D", options={'HIDDEN'})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={'HIDDEN', 'SKIP_SAVE'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    up_axis: EnumProperty(
        name="Up Axis", default='AUTO',
        items=(
            ('AUTO', "Auto", "Detect the vertical from the data: head above feet, the floor level, "
                             "POINT:Y_SCREEN, the body's spread"),
            ('X', "X", "The file's +X points up"),
            ('Y', "Y", "The file's +Y points up (OptiTrack, OpenSim, many game pipelines)"),
            ('Z', "Z", "The file's +Z points up (Vicon, Qualisys): no rotation"),
        ),
        description="Which of the file's axes points up; the take's root empty rotates it to Blender's Z",
    )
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
        layout.prop(self, "up_axis")
        layout.prop(self, "scale")
        layout.prop(self, "marker_size")
        layout.prop(self, "set_scene")
        layout.prop(self, "use_file_frames")
        row = layout.row()
        row.enabled = not self.use_file_frames
        row.prop(self, "start_frame")

    @guarded
    def invoke(self, context, event):
        # A dropped file (the FileHandler) comes with its path: ask for the options only.
        if self.properties.is_property_set("filepath") and hasattr(self, "invoke_popup"):
            return self.invoke_popup(context)
        return ImportHelper.invoke(self, context, event)

    @guarded
    def execute(self, context):
        paths = [os.path.join(self.directory, f.name) for f in self.files if f.name] or [self.filepath]
        keywords = self.as_keywords(ignore=("filter_glob", "files", "directory", "filepath"))
        return load(context, paths, report=self.report, **keywords)



def load(context, filepaths, *, report=print_report, up_axis: str = 'AUTO', scale: float = 1.0,
         set_scene: bool = True, use_file_frames: bool = True, start_frame: int = 1,
         marker_size: float = 0.02) -> set:
    """Import the C3D files ``filepaths`` (one collection per take) and make the last the panel's
    take; what Import C3D does. Files that cannot be read are skipped with a warning (an error when
    none could be imported); a failure part-way leaves nothing behind."""
    filepaths = [filepaths] if isinstance(filepaths, (str, os.PathLike)) else list(filepaths)
    build = dict(up_axis=up_axis, scale=scale, set_scene=set_scene, use_file_frames=use_file_frames,
                 start_frame=start_frame, marker_size=marker_size)
    roots, problems = [], []
    with transaction.unchanged_on_error(context):
        for path in filepaths:
            root = import_one(context, os.fspath(path), problems, report, **build)
            if root is not None:
                roots.append(root)
        for problem in problems:  # an error only when nothing could be imported
            report({'WARNING'} if roots else {'ERROR'}, problem)
        if not roots:
            return {'CANCELLED'}
        root = roots[-1]
        if set_scene:
            set_scene_from_take(context.scene, root)
        select_only(context, root)
        gap_list.refresh(context.scene, root)
    if context.scene.mocap_gapfill.prior_source == 'FOLDER':  # the Fill box says what the folder holds
        library.refresh_folder(str(root.get("mocap_source", "")))
    if len(filepaths) > 1:
        report({'INFO'}, f"Imported {len(roots)} of {len(filepaths)} files, one collection each")
    show_mocap_tab(context)
    return {'FINISHED'}


def import_one(context, path: str, problems: list, report, *, up_axis, scale, set_scene, use_file_frames,
               start_frame, marker_size):
    """Build one file's take (its own collection); None, the reason added to ``problems``, when it cannot."""
    try:
        take = read_c3d(path, notes=problems)  # the file's fill marking, where its residuals overrule it
    except (C3DError, MarkerSetError, OSError, ValueError) as error:
        problems.append(one_line(error, path))
        return None
    start = take.first_frame if use_file_frames else start_frame
    problem = take_problem(take, start, set_scene)
    if problem:
        problems.append(f"{os.path.basename(path)}: {problem}")
        return None
    name = os.path.splitext(os.path.basename(path))[0]
    up = up_axis_of(take, path, up_axis)
    root = take_data.build(context, take, name, scale=scale, start=start, marker_size=marker_size)
    set_up_axis(root, up)
    root["mocap_body_parts"] = body_parts(take.labels, take.positions, segments=learned_segments(take))
    generated = take.generated
    if generated is not None and generated.any():  # the file marks samples as calculated
        marking.mark_generated(root, generated)
        root[take_data.FILLS] = marking.records_from_ranges(take, generated)
    guess = "" if up.sure else " (a guess: set Up Axis if the take lies tilted)"
    report({'INFO'}, f"Imported {name}: {take.n_markers} markers, {take.n_frames} frames at {take.rate:g} Hz, "
                     f"{gap_text(root)}, up axis {up.axis} from {up.cue}{guess}; "
                     "the gaps are in the sidebar's Mocap tab (N)")
    return root


def gap_text(root) -> str:
    """The gaps as the gap list counts them (runs of samples without an observed key), with the
    ones the file filled itself and the share of samples still missing."""
    gaps, keyed, generated = gap_list.observed_gaps(root)
    by_file = sum(1 for g in gaps if generated[g.start:g.stop, g.marker].all())
    filled = f", {by_file} filled in the file" if by_file else ""
    return f"{len(gaps)} gaps{filled} ({100 * float((~keyed).mean()):.1f} % missing)"


def show_mocap_tab(context) -> None:
    """Open the Mocap tab in the 3D Viewports' sidebars, where the take's panels are."""
    screen = getattr(context, "screen", None)
    for area in getattr(screen, "areas", ()):
        if area.type != 'VIEW_3D':
            continue
        for region in area.regions:
            if region.type == 'UI':
                try:
                    region.active_panel_category = "Mocap"
                except (AttributeError, TypeError, ValueError):  # read-only in this Blender
                    pass


def learned_segments(take):
    """The take's rigid segments (``Take.segments``, core's segment model), or None when every
    marker has a part by its name or the take is too small to learn them from."""
    if all(named_part(label) for label, u in zip(take.labels, take.unlabelled) if not u):
        return None  # every marker has a name-given part: no need to learn the segments (~1 s)
    try:
        return take.segments
    except (ValueError, FloatingPointError):  # too few frames or markers to learn from
        return None


def up_axis_of(take, path: str, choice: str) -> axes.UpAxis:
    """The up axis the option gives: detected from the labelled markers for AUTO, else +choice."""
    if choice != 'AUTO':
        return axes.UpAxis("+" + choice, "given")
    keep = ~take.unlabelled
    labels = [label for label, k in zip(take.labels, keep) if k]
    return axes.detect_up_axis(take.positions[:, keep], labels, axes.screen_hint(path))


def set_up_axis(root, up: axes.UpAxis) -> None:
    """Rotate the root so the file's up axis is Blender's Z; the markers' keys stay in file axes."""
    root.rotation_mode = 'XYZ'
    root.rotation_euler = Matrix(up.rotation.tolist()).to_euler('XYZ')
    root["mocap_up_axis"] = up.axis
    root["mocap_up_cue"] = up.cue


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
