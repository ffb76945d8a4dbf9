"""Fill methods, declared by name: each module is imported (and registers itself in
``core.fill.METHODS``) the first time its method is used."""
from ..fill import METHODS

# In the order they were always registered (``METHODS`` lists them so).
for _name in ("datadriven", "kinematic", "linear", "pattern", "pca", "rigid", "spline", "auto"):
    METHODS.declare(_name, f"{__name__}.{_name}")
del _name
