"""Redraw what shows a take's fill state: Blender redraws a region only on an input event over it or
when it is tagged, and a fill that ends on a timer, an undo or a handler brings no such event."""
from __future__ import annotations

import bpy

AREAS = {'VIEW_3D', 'GRAPH_EDITOR', 'DOPESHEET_EDITOR'}


def tag_sidebars() -> None:
    """Tag every area that can show the Mocap panels, the gap list or the marker keys (all windows)."""
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        screen = window.screen
        for area in getattr(screen, "areas", ()):
            if area.type in AREAS:
                area.tag_redraw()
