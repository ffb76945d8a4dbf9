"""Bulk key I/O for F-curves: whole arrays through ``foreach_get`` / ``foreach_set``, never one key at a time.

Keys are written in frame order with linear interpolation, so ``fcurve.update()`` (sorting, handle
recalculation: the dominant cost of a bulk import) is not needed. Handles are left where
``keyframe_points.add`` puts them: linear and constant keys never read them, and Blender recomputes
them whenever a key is edited or its interpolation changed to Bezier.
"""
from __future__ import annotations

import numpy as np

from .anim_compat import LINEAR


def read(curve) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(co (n, 2) float32, type (n,) uint8, interpolation (n,) uint8) of every key of ``curve``."""
    points = curve.keyframe_points
    n = len(points)
    co = np.empty(2 * n, dtype=np.float32)
    kind = np.empty(n, dtype=np.uint8)  # uint8 matches Blender's char enums: the fast buffer path
    interpolation = np.empty(n, dtype=np.uint8)
    if n:
        points.foreach_get("co", co)
        points.foreach_get("type", kind)
        points.foreach_get("interpolation", interpolation)
    return co.reshape(n, 2), kind, interpolation


def read_co(curve) -> np.ndarray:
    points = curve.keyframe_points
    co = np.empty(2 * len(points), dtype=np.float32)
    if len(points):
        points.foreach_get("co", co)
    return co.reshape(-1, 2)


def read_types(curve) -> np.ndarray:
    points = curve.keyframe_points
    kind = np.empty(len(points), dtype=np.uint8)
    if len(points):
        points.foreach_get("type", kind)
    return kind


def write(curve, co: np.ndarray, kind: np.ndarray | int | None = None,
          interpolation: np.ndarray | int = LINEAR) -> None:
    """Make ``curve``'s keys exactly ``co`` (n, 2), sorted by frame, with the given types/interpolation.

    Existing keys are reused in place (their count adjusted), so this serves both a fresh curve and a
    rewrite after merging or deleting keys.
    """
    co = np.ascontiguousarray(co, dtype=np.float32).reshape(-1, 2)
    n = len(co)
    points = curve.keyframe_points
    old = len(points)
    if n < old:
        _clear(points)
        old = 0
    if n > old:
        points.add(n - old)
    if n == 0:
        return
    points.foreach_set("co", co.ravel())
    points.foreach_set("interpolation", _per_key(interpolation, n))
    if kind is not None:
        points.foreach_set("type", _per_key(kind, n))


def _per_key(value, n: int) -> np.ndarray:
    """uint8 per key (Blender's char enums take the fast buffer path only as uint8)."""
    if isinstance(value, np.ndarray) and value.shape == (n,) and value.dtype == np.uint8:
        return value
    return np.full(n, value, dtype=np.uint8) if np.ndim(value) == 0 else np.ascontiguousarray(value, dtype=np.uint8)


def _clear(points) -> None:
    if hasattr(points, "clear"):
        points.clear()
        return
    for index in range(len(points) - 1, -1, -1):  # very old APIs only
        points.remove(points[index], fast=True)
