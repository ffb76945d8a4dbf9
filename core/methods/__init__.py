"""Fill methods; importing a module registers it in ``core.fill.METHODS``."""
from . import linear, spline  # noqa: F401
