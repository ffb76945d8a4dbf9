"""Keys for moving through the gaps, in the 3D Viewport, Graph Editor and Dope Sheet.

Ctrl+Alt+Right / Left: next / previous unfilled gap; with Shift: any gap. No keymap of Blender's
default key configuration (4.2 to 5.x) binds these combinations (``tests/blender/test_navigation.py``
checks every keymap of the running Blender's ``blender_default`` key map). The entries go into the
add-on key configuration, so users can rebind them in Preferences > Keymap.
"""
from __future__ import annotations

import bpy

OPERATOR = "mocap_gapfill.jump_to_gap"
# (keymap name, space type) of the editors the keys work in.
KEYMAPS = (("3D View", 'VIEW_3D'), ("Graph Editor", 'GRAPH_EDITOR'), ("Dopesheet", 'DOPESHEET_EDITOR'))
# (key, ctrl, shift, alt, direction, unfilled_only)
KEYS = (
    ('RIGHT_ARROW', True, False, True, 'NEXT', True),
    ('LEFT_ARROW', True, False, True, 'PREVIOUS', True),
    ('RIGHT_ARROW', True, True, True, 'NEXT', False),
    ('LEFT_ARROW', True, True, True, 'PREVIOUS', False),
)
_entries: list = []  # (keymap, item) pairs this add-on added


def register() -> None:
    keyconfig = bpy.context.window_manager.keyconfigs.addon
    if keyconfig is None:  # background mode: no key configurations
        return
    for name, space in KEYMAPS:
        keymap = keyconfig.keymaps.new(name=name, space_type=space)
        for key, ctrl, shift, alt, direction, unfilled_only in KEYS:
            item = keymap.keymap_items.new(OPERATOR, key, 'PRESS', ctrl=ctrl, shift=shift, alt=alt)
            item.properties.direction = direction
            item.properties.unfilled_only = unfilled_only
            _entries.append((keymap, item))


def unregister() -> None:
    for keymap, item in _entries:
        try:
            keymap.keymap_items.remove(item)
        except (ReferenceError, RuntimeError):  # the key configuration went away first
            pass
    _entries.clear()
