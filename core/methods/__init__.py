"""Fill methods, one module each, declared by name in ``core.fill.METHODS``: a module is imported
(and registers its method) the first time its method is used."""
from ..fill import METHODS  # noqa: F401 (importing the package declares every built-in method)
