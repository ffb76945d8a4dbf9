"""Mocap Gap Fill: import C3D marker data, find and fill its gaps, export it back.

Wiring only: ``scene`` is the Blender data layer (no registration), ``ui`` registers the properties,
panels and preferences, ``operators`` the operators.
"""
if "operators" in locals():
    # Reload Scripts (F3): Blender re-runs this file; every submodule is imported afresh, so none
    # keeps old code (a reload of the package alone leaves its submodules as they were).
    import sys

    for _name in [name for name in sys.modules if name.startswith(__name__ + ".")]:
        del sys.modules[_name]
    for _name in ("operators", "scene", "ui"):  # else the import below only fetches these attributes
        globals().pop(_name)

from . import operators, scene, ui  # noqa: E402, F401 (scene: the data layer, for scripts)


def register() -> None:
    operators.register()
    ui.register()


def unregister() -> None:
    ui.unregister()
    operators.unregister()
