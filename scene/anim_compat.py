"""F-curves of an object's action on Blender 4.2 through 5.x.

Blender 4.4 moved F-curves into an action slot's channelbag and 5.0 removed ``Action.fcurves``;
4.2 and 4.3 only have ``Action.fcurves``. This is the one place that knows the difference.
"""
from __future__ import annotations

import bpy

try:  # 4.4+: layered actions with slots
    from bpy_extras.anim_utils import action_ensure_channelbag_for_slot, action_get_channelbag_for_slot
except ImportError:  # 4.2, 4.3
    action_ensure_channelbag_for_slot = action_get_channelbag_for_slot = None

LAYERED = action_ensure_channelbag_for_slot is not None


def fcurves(obj: bpy.types.Object, ensure: bool = False):
    """The F-curve collection animating ``obj``, or None when it has none and ``ensure`` is False.

    With ``ensure`` an action (named after the object) and, on 4.4+, a slot and channelbag are created.
    """
    adt = obj.animation_data
    if adt is None:
        if not ensure:
            return None
        adt = obj.animation_data_create()
    action = adt.action
    if action is None:
        if not ensure:
            return None
        action = bpy.data.actions.new(obj.name)
        adt.action = action
    if not LAYERED:
        return action.fcurves
    slot = adt.action_slot
    if slot is None:
        if not ensure:
            return None
        slot = action.slots.new(id_type='OBJECT', name=obj.name)
        adt.action_slot = slot
    if ensure:
        return action_ensure_channelbag_for_slot(action, slot).fcurves
    channelbag = action_get_channelbag_for_slot(action, slot)
    return channelbag.fcurves if channelbag is not None else None


def new_fcurve(curves, data_path: str, index: int = 0, group: str = ""):
    """``curves.new`` with the group keyword each API spells differently."""
    if LAYERED:
        return curves.new(data_path, index=index, group_name=group)
    return curves.new(data_path, index=index, action_group=group)


def find_fcurve(obj: bpy.types.Object, data_path: str, index: int = 0, ensure: bool = False, group: str = ""):
    """One F-curve of ``obj`` (created when ``ensure``), or None."""
    curves = fcurves(obj, ensure=ensure)
    if curves is None:
        return None
    curve = curves.find(data_path, index=index)
    if curve is None and ensure:
        curve = new_fcurve(curves, data_path, index, group)
    return curve


def _enum_value(prop: str, identifier: str) -> int:
    return bpy.types.Keyframe.bl_rna.properties[prop].enum_items[identifier].value


def keyframe_type_names() -> set[str]:
    return {item.identifier for item in bpy.types.Keyframe.bl_rna.properties["type"].enum_items}


# GENERATED marks invented keys (4.2+); BREAKDOWN is the fallback where it does not exist.
FILL_KEY_TYPE = "GENERATED" if "GENERATED" in keyframe_type_names() else "BREAKDOWN"
FILL_KEY = _enum_value("type", FILL_KEY_TYPE)
LINEAR = _enum_value("interpolation", "LINEAR")
CONSTANT = _enum_value("interpolation", "CONSTANT")
