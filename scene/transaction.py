"""All or nothing for operators that add a take: when the block fails, the scene is left as it was.

``unchanged_on_error`` records which objects, actions and collections exist and the scene settings an
import changes (fps, frame range, current frame, selection, active object, the panel's take); if the
block raises, every data-block it created is deleted, those settings are put back, and the
exception goes on to the operator.
"""
from __future__ import annotations

from contextlib import contextmanager

import bpy

from . import gap_list, take_data

_DATA = ("objects", "actions", "collections")  # deleted in this order: users before what they use
_RENDER = ("fps", "fps_base")
_SCENE = ("frame_start", "frame_end", "frame_current")


def _pointers(collection) -> set[int]:
    return {item.as_pointer() for item in collection}


class Snapshot:
    """What ``restore`` needs to undo an import into ``context``'s scene."""

    def __init__(self, context):
        scene = context.scene
        self.scene = scene
        self.view_layer = context.view_layer
        self.existing = {name: _pointers(getattr(bpy.data, name)) for name in _DATA}
        self.render = {name: getattr(scene.render, name) for name in _RENDER}
        self.frames = {name: getattr(scene, name) for name in _SCENE}
        self.selected = [obj.name for obj in self.view_layer.objects if obj.select_get()]
        active = self.view_layer.objects.active
        self.active = active.name if active is not None else None
        settings = scene.mocap_gapfill
        self.take = settings.take
        self.gap_index = settings.gap_index

    def restore(self) -> None:
        for name in _DATA:
            data = getattr(bpy.data, name)
            for item in [item for item in data if item.as_pointer() not in self.existing[name]]:
                data.remove(item)
        for name, value in self.render.items():
            setattr(self.scene.render, name, value)
        for name, value in self.frames.items():
            setattr(self.scene, name, value)
        objects = self.view_layer.objects
        for obj in objects:
            obj.select_set(obj.name in self.selected)
        objects.active = objects.get(self.active) if self.active else None
        self._restore_gap_list()

    def _restore_gap_list(self) -> None:
        settings = self.scene.mocap_gapfill
        settings.take = self.take
        try:
            gap_list.refresh(self.scene, self.take)  # None: an empty list
        except take_data.SceneTakeError:  # the earlier take was already broken: nothing to show
            gap_list.refresh(self.scene, None)
        settings.is_refreshing = True  # put the row back without selecting or jumping
        try:
            settings.gap_index = min(self.gap_index, len(settings.gaps) - 1)
        finally:
            settings.is_refreshing = False


@contextmanager
def unchanged_on_error(context):
    """Run the block; if it raises, put the scene back as it was and re-raise."""
    snapshot = Snapshot(context)
    try:
        yield snapshot
    except BaseException:
        snapshot.restore()
        raise
