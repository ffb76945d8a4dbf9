"""Redraw what shows a take's fill state: Blender redraws a region only on an input event over it or
when it is tagged, and a fill that ends on a timer, an undo or a handler brings no such event."""
from __future__ import annotations

import bpy

AREAS = {'VIEW_3D', 'GRAPH_EDITOR'}  # the editors whose sidebars hold the Mocap panels


def tag_sidebars() -> None:
    """Tag the sidebars that can show the Mocap panels and the gap list, in every window. Only the
    sidebars: a whole 3D Viewport redrawn at each step of a fill slows the fill and the handling
    of Esc (the viewport redraws by itself once the fill writes its keys)."""
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in getattr(window.screen, "areas", ()):
            if area.type in AREAS:
                for region in area.regions:
                    if region.type == 'UI':
                        region.tag_redraw()
