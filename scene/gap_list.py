"""The gap list of the panel, derived from the keys: a gap is a run of samples with no observed key.

``refresh`` reads the keys with ``foreach_get`` (x channel only), lets ``core.gaps`` find the runs,
and rebuilds the scene's ``mocap_gapfill.gaps`` collection. A gap whose samples all carry GENERATED
keys is shown as filled (or low confidence, when core said so), with the method and confidence the
fill stored on the take root; a gap with only some is partly filled, with how many samples remain.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.fill import LOW_CONFIDENCE
from ..core.gaps import find_gaps
from ..core.body_parts import named_part
from . import redraw, take_data


@dataclass(frozen=True)
class Summary:
    n_gaps: int
    n_filled: int
    missing_percent: float  # samples without any key (filled samples count as present)


def observed_gaps(root):
    """(gaps of the observed keys, keyed mask, generated mask)."""
    keyed, generated = take_data.key_masks(root)
    return find_gaps(~keyed | generated), keyed, generated


def refresh(scene, root) -> Summary:
    """Rebuild the list from ``root``'s keys and redraw what shows it. Another take than the list's
    starts with the list's filter, sort and selection reset."""
    settings = scene.mocap_gapfill
    items = settings.gaps
    items.clear()
    settings.list_generation += 1
    redraw.tag_sidebars()
    if root is None:
        settings.missing_percent = 0.0
        settings.gap_index = -1
        return Summary(0, 0, 0.0)
    if settings.take != root:
        reset_view(settings)
    gaps, keyed, generated = observed_gaps(root)
    labels = take_data.labels(root)
    rate = float(root["mocap_rate"])
    start = take_data.frame_start(root)
    records = take_data.fill_records(root)
    reasons = take_data.reasons(root)
    parts = take_data.body_parts(root)
    n_filled = 0
    settings.is_refreshing = True  # keep gap_index's update (select + jump) quiet while rebuilding
    try:
        for gap in gaps:
            item = items.add()
            label = labels[gap.marker]
            item.marker = label
            item.body_part = parts[gap.marker] if parts else named_part(label) or "other"
            item.marker_index = gap.marker
            item.start = gap.start
            item.stop = gap.stop
            item.frame_start = start + gap.start
            item.frame_end = start + gap.stop - 1
            item.seconds = gap.length / rate
            item.edge = gap.is_edge
            span = generated[gap.start:gap.stop, gap.marker]
            record = records.get(take_data.gap_key(gap.marker, gap.start, gap.stop), {}) if span.any() else {}
            item.status = row_status(span, record)
            item.method = str(record.get("method", "?")) if span.any() else ""
            item.confidence = float(record.get("confidence", 0.0))
            item.missing = int(span.size - span.sum())
            item.reason = row_reason(reasons, gap) if item.status != 'FILLED' else ""
            n_filled += bool(span.all())
        settings.missing_percent = 100.0 * float((~keyed).mean()) if keyed.size else 0.0
        settings.observed_missing_percent = 100.0 * float((~keyed | generated).mean()) if keyed.size else 0.0
        if settings.gap_index >= len(items):
            settings.gap_index = len(items) - 1
        settings.list_stamp = hash(tuple((g.marker_index, g.start, g.stop, g.status) for g in items)) & 0x7FFFFFFF
    finally:
        settings.is_refreshing = False
    settings.take = root
    return Summary(len(gaps), n_filled, settings.missing_percent)


def reset_view(settings) -> None:
    """The list's filter, sort and selection as for a new take."""
    settings.is_refreshing = True
    try:
        settings.gap_index = -1
        settings.filter_name = ""
        settings.filter_part = 'ALL'
        settings.filter_status = 'ALL'
        settings.sort_key = 'MARKER'
        settings.sort_reverse = False
    finally:
        settings.is_refreshing = False


def keep_summary(scene, root) -> None:
    """Show ``root``'s last fill summary until the list's rows or statuses change (a fill calls it
    after its refresh; a later rebuild that finds the same rows keeps it)."""
    last = root.get(take_data.LAST_FILL)
    if last is not None:
        last["stamp"] = scene.mocap_gapfill.list_stamp


def kept_summary(scene, root) -> dict | None:
    """The last fill's summary while the list is as that fill left it, else None."""
    settings = scene.mocap_gapfill
    last = root.get(take_data.LAST_FILL) if root is not None else None
    if last is None or settings.take != root or last.get("stamp") != settings.list_stamp:
        return None
    return last.to_dict()


def key_in(key: str, gap) -> bool:
    """Whether the fill record / reason key ``key`` is of a gap lying within ``gap``."""
    marker, start, stop = (int(part) for part in key.split("|"))
    return marker == gap.marker and gap.start <= start and stop <= gap.stop


def row_reason(reasons: dict, gap) -> str:
    """Why the last fill left (part of) the observed gap ``gap`` unfilled or low confidence."""
    found = [text for key, text in reasons.items() if key_in(key, gap)]
    return "; ".join(dict.fromkeys(found))


def row_gaps(gaps, item) -> list:
    """The gaps of ``gaps`` within the list row ``item`` (its observed gap): the row itself, or the
    runs of its samples that the file did not mark as calculated. By marker index: a
    StringProperty stops at a NUL, a label need not."""
    return [g for g in gaps if g.marker == item.marker_index and item.start <= g.start and g.stop <= item.stop]


def row_status(span: np.ndarray, record: dict) -> str:
    """UNFILLED, PARTIAL, LOW_CONFIDENCE or FILLED for a gap whose samples ``span`` marks GENERATED.

    A record written before core flagged low confidence (or read from a C3D file) has no flag: its
    confidence, when it has one, is compared with core's threshold."""
    if not span.all():
        return 'PARTIAL' if span.any() else 'UNFILLED'
    low = record.get("low_confidence")
    if low is None:
        low = "confidence" in record and float(record["confidence"]) < LOW_CONFIDENCE
    return 'LOW_CONFIDENCE' if low else 'FILLED'


def select_gap(context, index: int) -> None:
    """Select the gap's marker (only it) and move the playhead to the gap's first frame."""
    settings = context.scene.mocap_gapfill
    if not 0 <= index < len(settings.gaps):
        return
    item = settings.gaps[index]
    root = settings.take
    if not take_data.is_root(root):
        return
    try:
        obj = take_data.markers(root)[item.marker_index]
    except (take_data.SceneTakeError, IndexError):
        return
    view_layer = context.view_layer
    for other in view_layer.objects.selected:
        other.select_set(False)
    if view_layer.objects.get(obj.name) is not None:
        obj.select_set(True)
        view_layer.objects.active = obj
    context.scene.frame_set(item.frame_start)


def scope_gaps(context, root, gaps, scope: str, labels: list[str]):
    """The gaps of ``gaps`` that ``scope`` selects, or a string saying why there are none."""
    if scope == 'ALL':
        return list(gaps)
    if scope == 'SELECTED_GAP':
        settings = context.scene.mocap_gapfill
        if not 0 <= settings.gap_index < len(settings.gaps):
            return "no gap selected in the gap list"
        chosen = row_gaps(gaps, settings.gaps[settings.gap_index])
        return chosen or "the selected gap is no longer in the take (refresh the gap list)"
    selected = {obj.get(take_data.LABEL) for obj in context.selected_objects if take_data.root_of(obj) == root}
    selected.discard(None)
    if not selected:
        return "no markers of the take are selected"
    return [g for g in gaps if labels[g.marker] in selected]


def gap_masks(gaps, n_frames: int) -> dict[int, np.ndarray]:
    """Per marker index, a (frames,) bool mask of the samples its gaps in ``gaps`` cover."""
    masks: dict[int, np.ndarray] = {}
    for gap in gaps:
        mask = masks.setdefault(gap.marker, np.zeros(n_frames, dtype=bool))
        mask[gap.start:gap.stop] = True
    return masks
