"""BLAS threads inside fills.

numpy's and scipy's BLAS start one thread per core for every matrix product. The fill methods multiply
small matrices, many times, and gap events may run on a thread pool of their own: extra BLAS threads
then only compete for the same cores (on bpy 5.3, whose numpy starts more of them, Auto on
real_gaps/squat.c3d took 160-184 s instead of 30 s with one BLAS thread). ``blas_limited`` runs a
function with ``BLAS_THREADS`` BLAS threads (``threadpoolctl``) and restores the previous limits after.
"""
from __future__ import annotations

import functools
from contextlib import nullcontext

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - a Blender install without the bundled wheel still fills
    ThreadpoolController = None

BLAS_THREADS = 1
_controllers: list = []  # one ThreadpoolController: finding the loaded libraries costs ~25 ms a time


def limit_blas(threads: int = BLAS_THREADS):
    """A context manager limiting BLAS to ``threads`` threads (does nothing without threadpoolctl).

    The libraries are looked up once, at the first fill, after loading scipy's BLAS (``import core``
    does not load scipy: the fill methods that use it are imported when first used)."""
    if ThreadpoolController is None:
        return nullcontext()
    if not _controllers:
        import scipy.linalg  # noqa: F401  (its BLAS must be loaded to be found and limited)

        _controllers.append(ThreadpoolController())
    return _controllers[0].limit(limits=threads, user_api="blas")


def blas_limited(function):
    """Decorator: run ``function`` under ``limit_blas()``."""
    @functools.wraps(function)
    def limited(*args, **kwargs):
        with limit_blas():
            return function(*args, **kwargs)

    return limited
