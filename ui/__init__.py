"""UI: properties, panels, the gap list and preferences (drawing and settings only)."""
from . import panels, preferences, properties


def register() -> None:
    preferences.register()
    properties.register()
    panels.register()


def unregister() -> None:
    panels.unregister()
    properties.unregister()
    preferences.unregister()
