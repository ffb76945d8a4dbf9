"""The prior library: building / updating its cache from the folders in the preferences, the folder
list's operators, and the prior a fill uses ("this take", "library + this take" or "the other takes
in this take's folder", the last built or reused inside the fill's job).

Where the cache lives is ``scene.library``'s business; building it is a ``long_job.Job`` (a thread
interactively, straight through in scripts).
"""
from __future__ import annotations

import os

import bpy

from ..core import prior as core_prior
from ..core import shoot as core_shoot
from ..core.errors import MarkerSetError
from ..scene import library
from .guard import guarded, one_line
from .long_job import Job, LongJobMixin

PRIOR_METHODS = {"datadriven", "auto"}  # methods whose result depends on a prior


def prior_for_fill(context, take, source: str, method: str, notes: list | None = None):
    """The prior to pass to ``core.fill``: None for "this take" or the library cache; either way the
    data-driven method adds the take's own complete frames outside its gap events.

    A library whose marker set does not fit the take is not used: with ``notes`` the reason is
    appended there and the take's own frames are the prior (None); without, it is an error."""
    if method not in PRIOR_METHODS or source != 'LIBRARY':
        return None
    path = library.cache_path()
    if not os.path.isfile(path):
        raise ValueError("no library prior built yet (Preferences > Build / Update Prior)")
    prior = core_prior.prior_from_paths([path])  # read once per session while the cache is unchanged
    library.refresh_summary()
    lacking = [label for label in prior.labels if label not in take.labels]
    if lacking:
        name = os.path.basename(take.source_path) if take.source_path else "this take"
        text = (f"{name}: marker set does not fit the library prior ({len(prior.labels)} markers): no "
                f"{', '.join(lacking[:8])}{' ...' if len(lacking) > 8 else ''}")
        if notes is None:
            raise MarkerSetError(text)
        notes.append(f"{text}; filled from this take's own frames instead")
        return None
    return prior  # the data-driven method adds this take's own complete frames (with a margin) itself


class FolderPriorError(ValueError):
    """The take's folder offers no prior; the message says why."""


class FolderPriorStopped(FolderPriorError):
    """The fill was stopped while the folder's takes were read."""


def folder_prior_builder(take, method: str):
    """For "Other Takes in This Folder": ``build(progress)`` giving the folder's
    ``core.shoot.FolderPrior`` (the take left out; read or reused from the cache, so it runs in the
    fill's job, and a job cancelled meanwhile stops it between two files); None for a method without
    a prior; a ``FolderPriorError`` at once when the take's file or any other C3D file in its folder
    is missing (found by listing the folder; no take is read)."""
    if method not in PRIOR_METHODS:
        return None
    source = take.source_path or ""
    line = library.refresh_folder(source)
    if not source or not os.path.isfile(source) or not core_shoot.other_takes(source):
        raise FolderPriorError(line)
    cache = library.folder_cache_dir()  # on the main thread: bpy.utils finds the user folder

    def build(progress):
        answer = core_shoot.folder_prior(take, cache, progress=progress)
        if answer.prior is None:
            raise (FolderPriorStopped if answer.stopped else FolderPriorError)(answer.reason)
        return answer

    return build


def folder_prior_line(answer) -> str:
    """The report of the folder prior a fill used."""
    prior = answer.prior
    return (f"Prior: the {answer.takes} other take{'s' if answer.takes != 1 else ''} of this marker set in "
            f"{os.path.basename(answer.folder) or answer.folder} ({prior.n_frames:,} frames"
            f"{', cache reused' if answer.cached else ', cache updated'})")


def _folders_poll(cls, context) -> bool:
    prefs = library.preferences(context)
    if prefs is not None and any(item.path.strip() for item in prefs.library_folders):
        return True
    cls.poll_message_set("Add a library folder in the preferences first")
    return False


class MOCAP_GAPFILL_OT_build_prior(bpy.types.Operator, LongJobMixin):
    """Build the prior library cache, or update it with new and changed files of the library folders"""

    bl_idname = "mocap_gapfill.build_prior"
    bl_label = "Build / Update Prior"
    bl_options = {'REGISTER'}

    job_status = "Building the prior library..."
    timer_interval = 0.2

    poll = classmethod(_folders_poll)

    def job_start(self, context):
        folders = library.library_folders(context)
        missing = [f for f in folders if not os.path.isdir(f)]
        if not folders:
            self.report({'ERROR'}, "add a library folder in the preferences first")
            return None
        if missing:
            self.report({'ERROR'}, f"library folder not found: {missing[0]}")
            return None
        if not core_prior.c3d_files(folders):
            self.report({'ERROR'}, f"no C3D files in {', '.join(folders)}")
            return None
        path = library.cache_path()
        # update_prior reports no steps: the job's progress stays indeterminate.
        return Job(lambda progress: core_prior.update_prior(folders, path, keep_others=False),
                   name="mocap_gapfill prior")

    def job_finish(self, context, job: Job):
        library.refresh_summary()
        if job.error is not None:
            self.report({'ERROR'}, f"prior not built: {one_line(job.error)}")
            return {'CANCELLED'}
        prior = job.result
        self.report({'INFO'}, f"Prior: {prior.n_frames:,} frames of {len(prior.sources)} takes, "
                              f"{prior.nbytes / 2 ** 20:.1f} MiB, in {job.seconds:.1f} s")
        return {'FINISHED'}


class MOCAP_GAPFILL_OT_library_folder_add(bpy.types.Operator):
    """Add a folder of C3D files to the prior library"""

    bl_idname = "mocap_gapfill.library_folder_add"
    bl_label = "Add Library Folder"
    bl_options = {'REGISTER', 'INTERNAL'}

    directory: bpy.props.StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        if library.preferences(context) is not None:
            return True
        cls.poll_message_set("The add-on's preferences are not available")
        return False

    @guarded
    def execute(self, context):
        item = library.preferences(context).library_folders.add()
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

    index: bpy.props.IntProperty(default=0, options={'HIDDEN', 'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        prefs = library.preferences(context)
        if prefs is not None and len(prefs.library_folders) > 0:
            return True
        cls.poll_message_set("The prior library has no folders")
        return False

    @guarded
    def execute(self, context):
        folders = library.preferences(context).library_folders
        if not 0 <= self.index < len(folders):
            self.report({'ERROR'}, f"no library folder number {self.index + 1}")
            return {'CANCELLED'}
        folders.remove(self.index)
        return {'FINISHED'}


classes = (MOCAP_GAPFILL_OT_build_prior, MOCAP_GAPFILL_OT_library_folder_add, MOCAP_GAPFILL_OT_library_folder_remove)
