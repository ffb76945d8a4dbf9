"""Where the prior library cache lives, and its one-line summary for the panels.

The cache lives in the extension's user directory, ``bpy.utils.extension_path_user(package,
path="prior")``, never in the add-on folder (replaced on every update). When the add-on is not
running as an extension (a legacy add-on or the test suite) that call fails and the cache goes to
Blender's user config folder, ``<config>/mocap_gapfill/prior``. ``MOCAP_GAPFILL_PRIOR_DIR`` overrides
both (tests and batch jobs use it).

The priors of "Other Takes in This Folder" (``core.shoot.folder_prior``) are cached in the
``folders`` folder beside the library cache, never in the take's folder.

Panels never touch the disk while drawing: ``summary`` returns the line computed by
``refresh_summary`` (on register, after a build, after a fill loaded the cache), ``folder_line``
the one ``refresh_folder`` / ``keep_folder_line`` kept for a take's file.
"""
from __future__ import annotations

import os

import bpy

from ..core import prior as core_prior
from ..core import shoot as core_shoot

ADDON = __package__.rpartition(".")[0]  # "mocap_gapfill" or "bl_ext.<repo>.mocap_gapfill"
CACHE_NAME = "library.npz"
NOT_CHECKED = "library prior: not checked yet (Build / Update Prior in the preferences)"
FOLDERS_NAME = "folders"
_summaries: dict[str, str] = {}  # cache path -> summary line
_folder_lines: dict[str, str] = {}  # a take's source file -> what its folder offers as a prior


def cache_dir(create: bool = True) -> str:
    override = os.environ.get("MOCAP_GAPFILL_PRIOR_DIR")
    if override:
        if create:
            os.makedirs(override, exist_ok=True)
        return override
    try:
        return bpy.utils.extension_path_user(ADDON, path="prior", create=create)
    except (ValueError, AttributeError):  # not an extension: no extension user directory
        return bpy.utils.user_resource('CONFIG', path=os.path.join("mocap_gapfill", "prior"), create=create)


def cache_path(create: bool = True) -> str:
    """The cache file's path; ``create=False`` only computes it (no folder is made)."""
    return os.path.join(cache_dir(create), CACHE_NAME)


def preferences(context):
    addon = context.preferences.addons.get(ADDON)
    return addon.preferences if addon is not None else None


def library_folders(context) -> list[str]:
    prefs = preferences(context)
    if prefs is None:
        return []
    return [bpy.path.abspath(item.path) for item in prefs.library_folders if item.path.strip()]


def read_summary(path: str) -> str:
    """One line describing the cache file at ``path`` (reads its manifest)."""
    if not os.path.isfile(path):
        return "no library prior built"
    try:
        manifest = core_prior.read_manifest(path)
    except Exception:  # a broken cache must not break the panel
        return "library prior unreadable: rebuild it"
    sources = manifest.get("sources", [])
    frames = sum(int(s.get("kept") or 0) for s in sources)
    size = os.path.getsize(path) / 2 ** 20
    return (f"library prior: {frames:,} frames of {len(sources)} takes, "
            f"{len(manifest.get('labels', []))} markers, {size:.1f} MiB")


def refresh_summary() -> str:
    """Read the cache's summary now and keep it for ``summary``."""
    path = cache_path(create=False)
    _summaries[path] = read_summary(path)
    return _summaries[path]


def summary() -> str:
    """The kept summary of the current cache path (no disk access: safe in ``draw``)."""
    return _summaries.get(cache_path(create=False), NOT_CHECKED)


def folder_cache_dir(create: bool = True) -> str:
    """Where the priors of the other takes in a take's folder are cached: beside the library cache."""
    path = os.path.join(cache_dir(create), FOLDERS_NAME)
    if create:
        os.makedirs(path, exist_ok=True)
    return path


def refresh_folder(source: str) -> str:
    """What the folder of the take file ``source`` offers as a prior (lists the folder; reads no take),
    kept for ``folder_line``."""
    if not source or not os.path.isfile(source):
        line = "no prior from the folder: the take's file is not found"
    else:
        try:
            others = len(core_shoot.other_takes(source))
        except OSError as error:
            others, line = 0, f"no prior from the folder: cannot list it ({error.strerror or error})"
        else:
            name = os.path.basename(os.path.dirname(os.path.abspath(source))) or source
            line = (f"{others} other C3D file{'s' if others != 1 else ''} in {name}; the prior is built at the "
                    f"first fill, then reused" if others else f"no other C3D take in {name}: nothing to use")
    return keep_folder_line(source, line)


def keep_folder_line(source: str, line: str) -> str:
    _folder_lines[source] = line
    return line


def folder_line(source: str) -> str | None:
    """The kept line of ``source``'s folder (no disk access: safe in ``draw``); None when not checked."""
    return _folder_lines.get(source)
