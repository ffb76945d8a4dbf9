"""Fill methods; importing a module registers it in ``core.fill.METHODS``."""
from . import datadriven, kinematic, linear, pattern, pca, rigid, spline  # noqa: F401
from . import auto  # noqa: F401  (looks candidates up in METHODS at call time)
