"""Keep the gap list true after hand edits of marker keys, Remove Fill and undo / redo.

A ``depsgraph_update_post`` handler looks only at updates of Actions (key edits tag the action;
playback and viewport navigation do not), and for the markers whose action changed compares a
signature of their keys (the x channel's frames and key types, hashed) with the one of the last
check. Only when a signature differs is the list rebuilt (``gap_list.refresh``). ``undo_post`` and
``redo_post`` check every marker of the list's take the same way. ``generation`` counts the key
changes seen, so the overlay knows when to re-read its tracks.
"""
from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from ..scene import gap_list, key_cache, keys, take_data
from ..scene.anim_compat import find_fcurve

generation = 0
_signatures: dict[tuple[str, str], int] = {}  # (take root name, marker label) -> signature


def marker_signature(obj) -> int:
    """A hash of the x-location keys' frames and types: changes when a key is added, deleted, moved
    in time or changes type (GENERATED <-> keyframe), not when only its value is edited."""
    curve = find_fcurve(obj, "location", 0)
    if curve is None:
        return 0
    return hash((keys.read_co(curve)[:, 0].tobytes(), keys.read_types(curve).tobytes()))


def _changed(root, objects) -> bool:
    """Update the stored signatures of ``objects`` (markers of ``root``); True when any differed
    (or was not known yet: the list may predate it). The key cache forgets the rows of those
    markers, since its stamp (curve and key count) misses a key moved in time or retyped."""
    changed = []
    index = {label: m for m, label in enumerate(take_data.labels(root))}
    for obj in objects:
        label = str(obj.get(take_data.LABEL))
        signature = marker_signature(obj)
        if _signatures.get((root.name, label)) != signature:
            _signatures[root.name, label] = signature
            changed.append(index[label])
    if changed:
        masks = key_cache.get(root.session_uid, take_data.frame_start(root), len(index), take_data.n_frames(root))
        for m in changed:
            masks.stamps[m] = None
    return bool(changed)


def _list_take(scene):
    settings = getattr(scene, "mocap_gapfill", None)
    root = getattr(settings, "take", None) if settings is not None else None
    return root if take_data.is_root(root) and scene.objects.get(root.name) is not None else None


def remember(scene) -> None:
    """Store the signatures of the list's take as they are now (after a refresh by an operator)."""
    root = _list_take(scene)
    if root is not None:
        try:
            _changed(root, take_data.markers(root))
        except take_data.SceneTakeError:
            pass


def _refresh(scene, root) -> None:
    global generation
    generation += 1
    try:
        gap_list.refresh(scene, root)
    except take_data.SceneTakeError:  # a marker object was deleted: the panel says so on Refresh
        pass


@persistent
def on_depsgraph_update(scene, depsgraph) -> None:
    actions = {update.id.original for update in depsgraph.updates if isinstance(update.id, bpy.types.Action)}
    if not actions:
        return
    global generation
    generation += 1  # the overlay re-reads its tracks (values may have changed)
    root = _list_take(scene)
    if root is None:
        return
    try:
        objects = [obj for obj in take_data.markers(root)
                   if obj.animation_data is not None and obj.animation_data.action in actions]
    except take_data.SceneTakeError:
        return
    if objects and _changed(root, objects):
        _refresh(scene, root)


@persistent
def on_undo_redo(scene, *args) -> None:
    root = _list_take(scene)
    if root is None:
        return
    try:
        objects = take_data.markers(root)
    except take_data.SceneTakeError:
        return
    if _changed(root, objects):
        _refresh(scene, root)
    else:
        global generation
        generation += 1


@persistent
def on_load(*args) -> None:
    _signatures.clear()


_HANDLERS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.undo_post, on_undo_redo),
    (bpy.app.handlers.redo_post, on_undo_redo),
    (bpy.app.handlers.load_post, on_load),
)


def register() -> None:
    for handlers, function in _HANDLERS:
        if function not in handlers:
            handlers.append(function)


def unregister() -> None:
    for handlers, function in _HANDLERS:
        if function in handlers:
            handlers.remove(function)
    _signatures.clear()
