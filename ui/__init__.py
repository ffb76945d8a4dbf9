"""UI: properties, panels, the gap list and preferences (drawing and settings only)."""
from ..scene import library
from . import panels, preferences, properties


def register() -> None:
    preferences.register()
    properties.register()
    panels.register()
    library.refresh_summary()  # drawing never reads the disk: the cache's summary is kept


def unregister() -> None:
    panels.unregister()
    properties.unregister()
    preferences.unregister()
