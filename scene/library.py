"""Where the prior library cache lives, and its one-line summary for the panels.

The cache lives in the extension's user directory, ``bpy.utils.extension_path_user(package,
path="prior")``, never in the add-on folder (replaced on every update). When the add-on is not
running as an extension (a legacy add-on or the test suite) that call fails and the cache goes to
Blender's user config folder, ``<config>/mocap_gapfill/prior``. ``MOCAP_GAPFILL_PRIOR_DIR`` overrides
both (tests and batch jobs use it).

Panels never touch the disk while drawing: ``summary`` returns the line computed by
``refresh_summary`` (on register, after a build, after a fill loaded the cache).
"""
from __future__ import annotations

import os

import bpy

from ..core import prior as core_prior

ADDON = __package__.rpartition(".")[0]  # "mocap_gapfill" or "bl_ext.<repo>.mocap_gapfill"
CACHE_NAME = "library.npz"
NOT_CHECKED = "library prior: not checked yet (Build / Update Prior in the preferences)"
_summaries: dict[str, str] = {}  # cache path -> summary line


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
