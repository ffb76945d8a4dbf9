"""A take in the scene: build it from a ``core.Take`` and read it back from the keys.

Representation (docs/design.md#blender-side): a collection per take holding a root empty (custom properties carry the
metadata) and one child empty per marker, named by its clean label, whose location keys are the
observed samples in metres (plus ``GENERATED`` keys for filled samples). A gap is a sample frame with
no key. Each marker also has a derived constant-interpolation ``empty_display_size`` channel that is
(practically) 0 on missing samples, so an unfilled gap shows the marker as missing instead of sliding it along the
straight line between the keys around the gap, while the marker stays selectable and its F-curves
stay listed in the Graph Editor (a keyed ``hide_viewport`` would hide both).
"""
from __future__ import annotations

import os

import bpy
import numpy as np

from ..core.take import Take
from . import key_cache, keys
from .anim_compat import CONSTANT, FILL_KEY, fcurves, find_fcurve, new_fcurve

ROOT_FLAG = "mocap_gapfill_take"
LABEL = "mocap_label"
FILLS = "mocap_fills"  # root property: per filled gap "marker index|start|stop" -> {method, confidence}
REASONS = "mocap_reasons"  # root property: per gap key, why the last fill left it (partly) unfilled or low
LAST_FILL = "mocap_last_fill"  # root property: the counts of the last fill (its summary)
MM = 0.001  # metres per millimetre
# The smallest display size Blender allows (0.1 mm): a missing marker shrinks to an invisible point.
HIDDEN_SIZE = bpy.types.Object.bl_rna.properties["empty_display_size"].hard_min


class SceneTakeError(Exception):
    """The take in the scene is not usable (e.g. a marker object was deleted); the message says why."""


# ---- finding takes ---------------------------------------------------------------------------------

def is_root(obj) -> bool:
    return obj is not None and obj.get(ROOT_FLAG) is not None


def root_of(obj):
    """The take root of a root or marker object, else None."""
    if obj is None:
        return None
    if is_root(obj):
        return obj
    if obj.get(LABEL) is not None and is_root(obj.parent):
        return obj.parent
    return None


def scene_roots(scene) -> list:
    return [obj for obj in scene.objects if is_root(obj)]


def active_root(context):
    """The take the user works on: the active object's take, else the panel's take, else the only one."""
    root = root_of(getattr(context, "active_object", None))
    if root is not None:
        return root
    settings = getattr(context.scene, "mocap_gapfill", None)
    chosen = getattr(settings, "take", None) if settings is not None else None
    if is_root(chosen) and context.scene.objects.get(chosen.name) is not None:
        return chosen
    roots = scene_roots(context.scene)
    return roots[0] if len(roots) == 1 else None


def labels(root) -> list[str]:
    return [str(label) for label in root["mocap_labels"]]


def markers(root) -> list:
    """The marker objects of ``root`` in the take's marker order."""
    by_label = {child.get(LABEL): child for child in root.children if child.get(LABEL) is not None}
    missing = [label for label in labels(root) if label not in by_label]
    if missing:
        raise SceneTakeError(f"take {root.name!r}: marker object(s) {', '.join(missing[:5])} were deleted")
    return [by_label[label] for label in labels(root)]


def frame_start(root) -> int:
    return int(root["mocap_frame_start"])


def n_frames(root) -> int:
    return int(root["mocap_n_frames"])


def unit(root) -> float:
    """Blender units per millimetre."""
    return float(root["mocap_unit"])


# ---- building --------------------------------------------------------------------------------------

def build(context, take: Take, name: str, scale: float = 1.0, start: int | None = None,
          marker_size: float = 0.02) -> bpy.types.Object:
    """Create the collection, root and marker empties of ``take`` with keys on every observed sample.

    scale: multiplies the conversion to metres (1 = true size). start: Blender frame of the take's
    first sample (default: the file's first frame number).
    """
    start = take.first_frame if start is None else int(start)
    factor = MM * scale
    collection = bpy.data.collections.new(name)
    context.scene.collection.children.link(collection)
    root = bpy.data.objects.new(name, None)
    root.empty_display_type = 'ARROWS'
    root.empty_display_size = 0.2
    collection.objects.link(root)
    root[ROOT_FLAG] = 1
    root["mocap_source"] = os.path.abspath(take.source_path) if take.source_path else ""
    root["mocap_rate"] = float(take.rate)
    root["mocap_units"] = take.units
    root["mocap_first_frame"] = int(take.first_frame)
    root["mocap_frame_start"] = start
    root["mocap_n_frames"] = int(take.n_frames)
    root["mocap_unit"] = factor
    root["mocap_marker_size"] = float(marker_size)
    root["mocap_labels"] = list(take.labels)
    root["mocap_original_labels"] = list(take.original_labels)
    root["mocap_unlabelled"] = [int(u) for u in take.unlabelled]
    root[FILLS] = {}

    frames = np.arange(take.n_frames, dtype=np.float32) + start
    # (markers, 3, frames) float32 metres, each channel contiguous for the key buffers: one pass,
    # the product taken in float64 and rounded once to Blender's float32.
    metres = np.empty((take.n_markers, 3, take.n_frames), dtype=np.float32)
    np.multiply(take.positions.transpose(1, 2, 0), factor, out=metres, casting='unsafe')
    observed = ~np.isnan(metres).any(axis=1)  # (markers, frames)
    masks = key_cache.get(root.session_uid, start, take.n_markers, take.n_frames)
    for m, label in enumerate(take.labels):
        obj = bpy.data.objects.new(label, None)
        obj.empty_display_type = 'SPHERE'
        obj.empty_display_size = marker_size
        obj[LABEL] = label
        collection.objects.link(obj)
        obj.parent = root
        seen = observed[m]
        curves = fcurves(obj, ensure=True)
        co = np.empty((int(seen.sum()), 2), dtype=np.float32)
        co[:, 0] = frames[seen]
        for axis in range(3):
            co[:, 1] = metres[m, axis, seen]
            curve = new_fcurve(curves, "location", axis, label)
            keys.write(curve, co)
            if axis == 0:
                key_cache.store_row(masks, m, curve, seen, np.zeros_like(seen))
        if seen.any():
            obj.location = metres[m, :, np.argmax(seen)]
        _write_visibility(obj, seen, start, marker_size, curves)
    return root


def _write_visibility(obj, present: np.ndarray, start: int, size: float, curves=None) -> None:
    """Key ``empty_display_size``: ``size`` where the marker has a sample, HIDDEN_SIZE where it is missing."""
    curves = curves if curves is not None else fcurves(obj, ensure=True)
    curve = curves.find("empty_display_size")
    if curve is None:
        curve = new_fcurve(curves, "empty_display_size", 0, obj.get(LABEL, ""))
    present = np.asarray(present, dtype=bool)
    changes = np.flatnonzero(present[1:] != present[:-1]) + 1
    at = np.concatenate(([0], changes)) if len(present) else np.zeros(0, dtype=int)
    co = np.column_stack((at + start, np.where(present[at], size, HIDDEN_SIZE)))
    keys.write(curve, co, interpolation=CONSTANT)


# ---- reading ---------------------------------------------------------------------------------------

def _samples(root, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of key frames and which of them fall exactly on a sample of the take."""
    rel = frames - np.float32(frame_start(root))  # float32 holds whole frame numbers exactly
    index = rel.astype(np.int64)
    valid = (index == rel) & (index >= 0) & (index < n_frames(root))
    return index, valid


def key_masks(root, fresh: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(keyed, generated): (frames, markers) bool from the x-location keys only (the gap list).

    Rows are kept between calls (``key_cache``) and read again only for markers whose x curve
    changed its key count or identity; ``fresh`` reads every row (after editing keys by hand).
    The arrays are read-only views.
    """
    objs = markers(root)
    masks = key_cache.get(root.session_uid, frame_start(root), len(objs), n_frames(root))
    for m, obj in enumerate(objs):
        curve = find_fcurve(obj, "location", 0)
        if fresh or masks.stamps[m] != key_cache.stamp(curve):
            key_cache.store_row(masks, m, curve, *_row(root, curve))
    keyed, generated = masks.keyed.T.view(), masks.generated.T.view()
    keyed.flags.writeable = generated.flags.writeable = False
    return keyed, generated


def _row(root, curve, co: np.ndarray | None = None, kind: np.ndarray | None = None):
    """(keyed, generated) (frames,) masks of one curve's keys."""
    n = n_frames(root)
    keyed = np.zeros(n, dtype=bool)
    generated = np.zeros(n, dtype=bool)
    if curve is None:
        return keyed, generated
    co = keys.read_co(curve) if co is None else co
    index, valid = _samples(root, co[:, 0])
    kind = keys.read_types(curve) if kind is None else kind
    keyed[index[valid]] = True
    generated[index[valid & (kind == FILL_KEY)]] = True
    return keyed, generated


def read(root, include_generated: bool = True) -> tuple[Take, np.ndarray]:
    """The take from the keys, and a (frames, markers) mask of samples that come from GENERATED keys.

    include_generated=False leaves filled samples NaN: the take as observed.
    A sample counts only when all three location channels have a key on it.
    """
    n = n_frames(root)
    objs = markers(root)
    factor = unit(root)
    positions = np.full((n, len(objs), 3), np.nan)
    generated = np.zeros((n, len(objs)), dtype=bool)
    for m, obj in enumerate(objs):
        for axis in range(3):
            curve = find_fcurve(obj, "location", axis)
            if curve is None:
                positions[:, m] = np.nan
                break
            co, kind, _ = keys.read(curve)
            index, valid = _samples(root, co[:, 0])
            gen = kind == FILL_KEY
            use = valid if include_generated else valid & ~gen
            column = np.full(n, np.nan)
            column[index[use]] = co[use, 1].astype(np.float64) / factor  # float64: float32 / factor loses an ulp
            positions[:, m, axis] = column
            if axis == 0:
                generated[index[valid & gen], m] = True
    missing = np.isnan(positions).any(axis=2)
    positions[missing] = np.nan
    if include_generated:
        generated &= ~missing
    take = Take(
        labels=labels(root), positions=positions, rate=float(root["mocap_rate"]),
        first_frame=int(root["mocap_first_frame"]), units=str(root["mocap_units"]),
        original_labels=[str(s) for s in root["mocap_original_labels"]],
        unlabelled=np.array([bool(u) for u in root["mocap_unlabelled"]], dtype=bool),
        source_path=str(root["mocap_source"]) or None,
    )
    return take, generated


def read_for_fill(root) -> tuple[Take, np.ndarray]:
    """The take a fill starts from, and the mask of GENERATED samples it may replace.

    Filled samples are NaN (a new fill replaces this session's fills), except those the file
    itself marked as calculated (``file_calculated``): like ``python -m core fill`` on the file,
    a fill keeps them as data.
    """
    take, generated = read(root, include_generated=True)
    replaceable = generated & ~file_calculated(root, generated)
    positions = np.where(replaceable[..., None], np.nan, take.positions)
    return take.with_positions(positions), replaceable


def file_calculated(root, generated: np.ndarray) -> np.ndarray:
    """(frames, markers) bool: the samples of ``generated`` that the file itself marked as calculated
    (fill records ``from_file``, their ``runs``), not a fill of this session. Fill Gaps keeps them
    as data and Remove Fill leaves them; only removing their gap's row explicitly deletes them."""
    kept = np.zeros(generated.shape, dtype=bool)
    own = np.zeros(generated.shape, dtype=bool)
    for key, record in fill_records(root).items():
        marker, start, stop = (int(part) for part in key.split("|"))
        if marker >= kept.shape[1]:
            continue
        if not record.get("from_file"):
            own[start:stop, marker] = True
            continue
        runs = [int(r) for r in record.get("runs", (start, stop))]
        for first, last in zip(runs[::2], runs[1::2]):
            kept[first:last, marker] = generated[first:last, marker]
    # a take imported before records had runs: its file record spans the whole gap, this session's
    # fills inside it have their own records
    return kept & ~own


# ---- writing fills back ----------------------------------------------------------------------------

def rewrite(root, marker: int, drop: np.ndarray, add: np.ndarray | None = None,
            values: np.ndarray | None = None, obj=None) -> int:
    """Delete the GENERATED keys of one marker on samples ``drop`` and add GENERATED keys.

    drop: (frames,) bool. add: (frames,) bool of samples to key with ``values`` (frames, 3) mm.
    Observed (non-GENERATED) keys are never touched, and no key is added on a frame where the
    channel already has one. The marker's display-size channel is re-derived from its new keys and
    its row of the kept key masks is updated. Returns the number of samples keyed (x channel).
    """
    obj = obj if obj is not None else markers(root)[marker]
    start = frame_start(root)
    n_add = 0
    for axis in range(3):
        curve = find_fcurve(obj, "location", axis, ensure=True, group=obj.get(LABEL, ""))
        co, kind, interpolation = keys.read(curve)
        axis_values = None if add is None else values[:, axis] * unit(root)
        co, kind, interpolation, n_new = _merge_keys(root, co, kind, interpolation, drop, add, axis_values)
        keys.write(curve, co, kind, interpolation)
        if axis == 0:
            n_add = n_new
            present, generated = _row(root, curve, co, kind)
            masks = key_cache.get(root.session_uid, start, len(root["mocap_labels"]), n_frames(root))
            key_cache.store_row(masks, marker, curve, present, generated)
    _write_visibility(obj, present, start, float(root.get("mocap_marker_size", 0.02)))
    return n_add


def _merge_keys(root, co, kind, interpolation, drop, add, values):
    """One curve's keys (co, type, interpolation) without its GENERATED keys on ``drop`` samples and
    with new GENERATED linear keys (``values``, Blender units) on ``add`` samples that have no key."""
    index, valid = _samples(root, co[:, 0])
    packed = co.view(np.uint64).ravel()  # one 8-byte item per key: 1-D indexing is ~20x faster
    remove = (kind == FILL_KEY) & valid & drop[np.clip(index, 0, len(drop) - 1)]
    if remove.any():
        keep = ~remove
        packed, kind, interpolation, index, valid = (packed[keep], kind[keep], interpolation[keep],
                                                     index[keep], valid[keep])
    new = np.zeros(0, dtype=np.int64)
    if add is not None:
        keyed = np.zeros(len(drop), dtype=bool)
        keyed[index[valid]] = True
        new = np.flatnonzero(add & ~keyed)
    if not len(new):
        return packed.view(np.float32).reshape(-1, 2), kind, interpolation, 0
    new_co = np.empty((len(new), 2), dtype=np.float32)
    new_co[:, 0] = new + frame_start(root)
    new_co[:, 1] = values[new]
    # Both runs are sorted: the new keys go to their sorted slots among the old ones.
    old_frames = packed.view(np.float32).reshape(-1, 2)[:, 0]
    is_new = np.zeros(len(packed) + len(new), dtype=bool)
    is_new[np.searchsorted(old_frames, new_co[:, 0]) + np.arange(len(new))] = True
    merged = _merge(packed, new_co.view(np.uint64).ravel(), is_new)
    return (merged.view(np.float32).reshape(-1, 2), _merge(kind, np.uint8(FILL_KEY), is_new),
            _merge(interpolation, np.uint8(keys.LINEAR), is_new), len(new))


def _merge(old: np.ndarray, new, is_new: np.ndarray) -> np.ndarray:
    out = np.empty(len(is_new), dtype=old.dtype)
    out[~is_new] = old
    out[is_new] = new
    return out


def refresh_visibility(root) -> None:
    """Re-derive every marker's display-size channel from its keys (after editing keys by hand)."""
    keyed, _ = key_masks(root, fresh=True)
    size = float(root.get("mocap_marker_size", 0.02))
    for m, obj in enumerate(markers(root)):
        _write_visibility(obj, keyed[:, m], frame_start(root), size)
    tag_update(root)


def tag_update(root) -> None:
    """Tell the depsgraph the markers' animation changed."""
    for obj in markers(root):
        adt = obj.animation_data
        if adt is not None and adt.action is not None:
            adt.action.update_tag()
        obj.update_tag(refresh={'OBJECT', 'TIME'})


def body_parts(root) -> list[str]:
    """The body part of every marker, computed on import (``core.body_parts``); [] for older takes."""
    parts = root.get("mocap_body_parts")
    return [str(p) for p in parts] if parts is not None and len(parts) == len(root["mocap_labels"]) else []


def gap_key(marker: int, start: int, stop: int) -> str:
    """The fill record's key of a gap: by marker index, since a label can exceed the 63 bytes of an
    IDProperty name or hold a NUL."""
    return f"{marker}|{start}|{stop}"


def fill_records(root) -> dict:
    records = root.get(FILLS)
    return records.to_dict() if records is not None and hasattr(records, "to_dict") else {}


def reasons(root) -> dict:
    """Gap key -> why the last fill of that gap left it (or part of it) unfilled, or low confidence."""
    found = root.get(REASONS)
    return found.to_dict() if found is not None and hasattr(found, "to_dict") else {}


def has_fills(root, from_file: bool = False) -> bool:
    """Whether a fill of this session is recorded in this take (cheap: for polls); ``from_file``:
    or one the file came with."""
    records = root.get(FILLS) if root is not None else None
    if records is None:
        return False
    return any(from_file or not (hasattr(record, "get") and record.get("from_file")) for record in records.values())
