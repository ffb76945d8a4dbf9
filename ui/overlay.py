"""The viewport overlay: the selected markers' trajectories around the current frame, fills visible.

A ``SpaceView3D`` draw handler (added on register, removed on unregister) draws, when the Take
panel's Show Fills is on, the arrays ``core.overlay.trajectory_overlay`` computes: observed samples
white, filled ones in their method's colour with alpha from confidence, low-confidence fills red,
unfilled gaps dashed magenta. The marker tracks are read from the keys only when the selection, the
keys (``list_watch.generation``) or the root's transform change, so redraws during playback only
slice cached arrays.
"""
from __future__ import annotations

import bpy
import numpy as np

from ..core.overlay import FillRange, trajectory_overlay
from ..scene import keys, take_data
from ..scene.anim_compat import FILL_KEY, find_fcurve
from . import list_watch

_handle = None
_cache: dict = {}  # one entry: key -> (positions world (frames, k, 3), generated (frames, k), labels)


def _selected(context, root) -> list[int]:
    names = [obj.name for obj in context.selected_objects if take_data.root_of(obj) == root and obj != root]
    objects = take_data.markers(root)
    chosen = set(names)
    return [m for m, obj in enumerate(objects) if obj.name in chosen]


def _read_tracks(root, indices: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(frames, k, 3) local key values (NaN without a key on all three channels) and GENERATED mask."""
    n, start = take_data.n_frames(root), np.float32(take_data.frame_start(root))
    objects = take_data.markers(root)
    positions = np.full((n, len(indices), 3), np.nan)
    generated = np.zeros((n, len(indices)), dtype=bool)
    for column, m in enumerate(indices):
        for axis in range(3):
            curve = find_fcurve(objects[m], "location", axis)
            if curve is None:
                positions[:, column] = np.nan
                break
            co, kind, _ = keys.read(curve)
            rel = co[:, 0] - start
            index = rel.astype(np.int64)
            valid = (index == rel) & (index >= 0) & (index < n)
            values = np.full(n, np.nan)
            values[index[valid]] = co[valid, 1]
            positions[:, column, axis] = values
            if axis == 0:
                generated[index[valid & (kind == FILL_KEY)], column] = True
    missing = np.isnan(positions).any(axis=2)
    positions[missing] = np.nan
    return positions, generated & ~missing


def _fills(root, indices: list[int]) -> list[FillRange]:
    """The recorded fills of the chosen markers (records keyed "marker|start|stop"), by column."""
    column = {m: c for c, m in enumerate(indices)}
    out = []
    for key, record in take_data.fill_records(root).items():
        marker, start, stop = (int(part) for part in key.split("|"))
        if marker in column:
            out.append(FillRange(column[marker], start, stop, str(record.get("method", "")),
                                 float(record.get("confidence", 1.0))))
    return out


def geometry(context):
    """The overlay's ``OverlayGeometry`` for the active take's selected markers, or None."""
    settings = getattr(context.scene, "mocap_gapfill", None)
    root = take_data.active_root(context)
    if settings is None or root is None:
        return None
    try:
        indices = _selected(context, root)
    except take_data.SceneTakeError:
        return None
    if not indices:
        return None
    matrix = np.array(root.matrix_world, dtype=np.float64)
    key = (root.name, tuple(indices), list_watch.generation, matrix.tobytes())
    if key not in _cache:
        local, generated = _read_tracks(root, indices)
        world = local @ matrix[:3, :3].T + matrix[:3, 3]
        _cache.clear()
        _cache[key] = (world, generated, _fills(root, indices))
    world, generated, fills = _cache[key]
    centre = context.scene.frame_current - take_data.frame_start(root)
    return trajectory_overlay(world, generated, fills, range(len(indices)), centre, settings.overlay_window)


def _shader(*names):
    import gpu

    for name in names:
        try:
            return gpu.shader.from_builtin(name)
        except (ValueError, TypeError):
            continue
    raise ValueError(f"none of the built-in shaders {names}")


def draw() -> None:
    context = bpy.context
    settings = getattr(context.scene, "mocap_gapfill", None)
    if settings is None or not settings.show_overlay:
        return
    shape = geometry(context)
    if shape is None or len(shape.points) == 0:
        return
    import gpu
    from gpu_extras.batch import batch_for_shader

    gpu.state.blend_set('ALPHA')
    if len(shape.lines):
        lines = _shader('POLYLINE_SMOOTH_COLOR')
        lines.uniform_float("viewportSize", gpu.state.viewport_get()[2:])
        lines.uniform_float("lineWidth", 2.0)
        batch_for_shader(lines, 'LINES', {"pos": shape.lines, "color": shape.line_colours}).draw(lines)
    points = _shader('POINT_FLAT_COLOR', 'FLAT_COLOR')
    gpu.state.point_size_set(6.0)
    batch_for_shader(points, 'POINTS', {"pos": shape.points, "color": shape.point_colours}).draw(points)
    gpu.state.point_size_set(1.0)
    gpu.state.blend_set('NONE')


def register() -> None:
    global _handle
    if _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(draw, (), 'WINDOW', 'POST_VIEW')


def unregister() -> None:
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, 'WINDOW')
        _handle = None
    _cache.clear()
