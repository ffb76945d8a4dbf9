"""The prior library: its cache file, building / updating it from the folders in the preferences,
and the prior a fill uses ("this take" or "library + this take").

The cache lives in the extension's user directory, ``bpy.utils.extension_path_user(package,
path="prior")``, never in the add-on folder (replaced on every update). When the add-on is not
running as an extension (a legacy add-on or the test suite) that call fails and the cache goes to
Blender's user config folder, ``<config>/mocap_gapfill/prior``. ``MOCAP_GAPFILL_PRIOR_DIR`` overrides
both (tests and batch jobs use it).
"""
from __future__ import annotations

import os
import threading
import time

import bpy

from ..core import prior as core_prior
from ..core.errors import C3DError, MarkerSetError
from .guard import guarded

ADDON = __package__.rpartition(".")[0]  # "mocap_gapfill" or "bl_ext.<repo>.mocap_gapfill"
CACHE_NAME = "library.npz"
PRIOR_METHODS = {"datadriven", "auto"}  # methods whose result depends on a prior


def cache_dir() -> str:
    override = os.environ.get("MOCAP_GAPFILL_PRIOR_DIR")
    if override:
        os.makedirs(override, exist_ok=True)
        return override
    try:
        return bpy.utils.extension_path_user(ADDON, path="prior", create=True)
    except (ValueError, AttributeError):  # not an extension: no extension user directory
        return bpy.utils.user_resource('CONFIG', path=os.path.join("mocap_gapfill", "prior"), create=True)


def cache_path() -> str:
    return os.path.join(cache_dir(), CACHE_NAME)


def preferences(context):
    addon = context.preferences.addons.get(ADDON)
    return addon.preferences if addon is not None else None


def library_folders(context) -> list[str]:
    prefs = preferences(context)
    if prefs is None:
        return []
    return [bpy.path.abspath(item.path) for item in prefs.library_folders if item.path.strip()]


def cache_summary(path: str | None = None) -> str:
    """One line for the panel: the cache's size, or that there is none."""
    path = path or cache_path()
    if not os.path.isfile(path):
        return "no library prior built"
    try:
        manifest = core_prior.read_manifest(path)
    except Exception:  # a broken cache must not break drawing
        return "library prior unreadable: rebuild it"
    sources = manifest.get("sources", [])
    frames = sum(int(s.get("kept") or 0) for s in sources)
    size = os.path.getsize(path) / 2 ** 20
    return (f"library prior: {frames:,} frames of {len(sources)} takes, "
            f"{len(manifest.get('labels', []))} markers, {size:.1f} MiB")


def prior_for_fill(context, take, source: str, method: str):
    """The prior to pass to ``core.fill``: None for "this take" or the library cache; either way the
    data-driven method adds the take's own complete frames outside its gap events."""
    if method not in PRIOR_METHODS or source != 'LIBRARY':
        return None
    path = cache_path()
    if not os.path.isfile(path):
        raise ValueError("no library prior built yet (Preferences > Build / Update Prior)")
    library = core_prior.load_prior(path)
    lacking = [label for label in library.labels if label not in take.labels]
    if lacking:
        raise MarkerSetError(f"{take.source_path or 'this take'}: marker set does not fit the library prior: "
                             f"no {', '.join(lacking[:8])}{' ...' if len(lacking) > 8 else ''}")
    return library  # the data-driven method adds this take's own complete frames (with a margin) itself


class MOCAP_GAPFILL_OT_build_prior(bpy.types.Operator):
    """Build the prior library cache, or update it with new and changed files of the library folders"""

    bl_idname = "mocap_gapfill.build_prior"
    bl_label = "Build / Update Prior"
    bl_options = {'REGISTER'}

    _thread = None
    _timer = None

    def _start(self, context):
        folders = library_folders(context)
        missing = [f for f in folders if not os.path.isdir(f)]
        if not folders:
            self.report({'ERROR'}, "add a library folder in the preferences first")
            return False
        if missing:
            self.report({'ERROR'}, f"library folder not found: {missing[0]}")
            return False
        if not core_prior.c3d_files(folders):
            self.report({'ERROR'}, f"no C3D files in {', '.join(folders)}")
            return False
        self._folders = folders
        self._path = cache_path()
        self._error = None
        self._prior = None
        self._seconds = 0.0
        return True

    def _run(self):
        began = time.perf_counter()
        try:
            self._prior = core_prior.update_prior(self._folders, self._path, keep_others=False)
        except (C3DError, MarkerSetError, OSError, ValueError) as error:
            self._error = error
        except Exception as error:  # reported, never raised into the UI
            self._error = error
        self._seconds = time.perf_counter() - began

    def _finish(self):
        if self._error is not None:
            self.report({'ERROR'}, f"prior not built: {str(self._error).splitlines()[0]}")
            return {'CANCELLED'}
        prior = self._prior
        self.report({'INFO'}, f"Prior: {prior.n_frames:,} frames of {len(prior.sources)} takes, "
                              f"{prior.nbytes / 2 ** 20:.1f} MiB, in {self._seconds:.1f} s")
        return {'FINISHED'}

    @guarded
    def execute(self, context):
        if not self._start(context):
            return {'CANCELLED'}
        self._run()
        return self._finish()

    @guarded
    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if not self._start(context):
            return {'CANCELLED'}
        self._thread = threading.Thread(target=self._run, name="mocap_gapfill prior", daemon=True)
        self._thread.start()
        wm = context.window_manager
        wm.progress_begin(0, 1)  # update_prior reports no steps: an indeterminate busy indicator
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        context.workspace.status_text_set("Building the prior library...")
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type != 'TIMER' or self._thread.is_alive():
            if event.type == 'TIMER':
                context.window_manager.progress_update(0)
            return {'PASS_THROUGH'}
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        return self._finish()


class MOCAP_GAPFILL_OT_library_folder_add(bpy.types.Operator):
    """Add a folder of C3D files to the prior library"""

    bl_idname = "mocap_gapfill.library_folder_add"
    bl_label = "Add Library Folder"
    bl_options = {'REGISTER', 'INTERNAL'}

    directory: bpy.props.StringProperty(subtype='DIR_PATH')

    @guarded
    def execute(self, context):
        prefs = preferences(context)
        if prefs is None:
            self.report({'ERROR'}, "add-on preferences not found")
            return {'CANCELLED'}
        item = prefs.library_folders.add()
        item.path = self.directory
        return {'FINISHED'}

    @guarded
    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}


class MOCAP_GAPFILL_OT_library_folder_remove(bpy.types.Operator):
    """Remove a folder from the prior library"""

    bl_idname = "mocap_gapfill.library_folder_remove"
    bl_label = "Remove Library Folder"
    bl_options = {'REGISTER', 'INTERNAL'}

    index: bpy.props.IntProperty(default=0)

    @guarded
    def execute(self, context):
        prefs = preferences(context)
        if prefs is None or not 0 <= self.index < len(prefs.library_folders):
            return {'CANCELLED'}
        prefs.library_folders.remove(self.index)
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_build_prior, MOCAP_GAPFILL_OT_library_folder_add, MOCAP_GAPFILL_OT_library_folder_remove)
