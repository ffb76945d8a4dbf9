"""Mocap Gap Fill: import C3D marker data, find and fill its gaps, export it back.

Wiring only: ``scene`` is the Blender data layer (no registration), ``ui`` registers the properties,
panels and preferences, ``operators`` the operators.
"""
_need_reload = "operators" in locals()
from . import operators, scene, ui  # noqa: E402

if _need_reload:
    import importlib

    scene = importlib.reload(scene)
    operators = importlib.reload(operators)
    ui = importlib.reload(ui)


def register() -> None:
    operators.register()
    ui.register()


def unregister() -> None:
    ui.unregister()
    operators.unregister()
