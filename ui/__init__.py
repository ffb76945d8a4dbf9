"""UI: properties, panels, the gap list, preferences, the viewport overlay, the navigation keys and the
handlers that keep the gap list true (drawing and settings only)."""
from ..scene import library
from . import keymap, list_watch, overlay, panels, preferences, properties


def register() -> None:
    preferences.register()
    properties.register()
    panels.register()
    overlay.register()
    list_watch.register()
    keymap.register()
    library.refresh_summary()  # drawing never reads the disk: the cache's summary is kept


def unregister() -> None:
    keymap.unregister()
    list_watch.unregister()
    overlay.unregister()
    panels.unregister()
    properties.unregister()
    preferences.unregister()
