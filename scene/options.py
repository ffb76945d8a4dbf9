"""Enum items shared by the scene settings (``ui.properties``) and the operators' properties."""
from __future__ import annotations

from ..core.fill import METHODS

# Menu order and the enum's stable numbers; a method appears only when core has registered it.
METHOD_ORDER = (
    ("auto", "Auto", "Per gap event, the method expected to be best (validated on nearby data)"),
    ("datadriven", "Data-driven", "Prior database of poses, k nearest neighbours, energy minimisation"),
    ("rigid", "Rigid Body", "Rigid-body fit of visible markers of the same segment"),
    ("pca", "PCA", "Marker inter-correlation (PCA) within the take"),
    ("spline", "Spline", "Spline through the valid data either side"),
    ("linear", "Linear", "Straight line across the gap"),
    ("kinematic", "Kinematic", "The segment turns relative to its parent across the gap, its shape and length kept"),
    ("pattern", "Pattern", "Follows the trajectory of the most rigid visible marker, offset blended across the gap"),
)


def method_items(methods=METHODS) -> tuple:
    """Enum items (identifier, name, description, number) of the methods in ``methods``."""
    items = tuple((name.upper(), label, text, number)
                  for number, (name, label, text) in enumerate(METHOD_ORDER) if name in methods)
    return items or (('NONE', "None", "No fill method is available", 99),)


# Static: core registers its methods on import, before the add-on defines its properties.
METHOD_ITEMS = method_items()

SCOPES = (
    ('ALL', "All Gaps", "Every gap of the take"),
    ('SELECTED_GAP', "Selected Gap", "The gap selected in the gap list"),
    ('SELECTED_MARKERS', "Selected Markers", "Every gap of the selected markers"),
)
PRIOR_SOURCES = (
    ('TAKE', "This Take", "The take's own complete frames are the prior (no library needed)"),
    ('LIBRARY', "Library + This Take", "The prior library cache (Preferences) plus this take's complete frames"),
    ('FOLDER', "Other Takes in This Folder", "The other C3D takes in the folder of this take's file with its marker "
                                             "set (the shoot; built at the first fill and cached), plus this take's "
                                             "complete frames"),
)
