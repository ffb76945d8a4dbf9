"""Per take, the (keyed, generated) sample masks of the markers' x-location keys, kept between calls.

Reading every key of every marker is the gap list's whole cost on a long take (41 curves of 72,000
keys). The masks change only when keys change, so they are kept with a stamp per marker, the x
curve's address and key count, which costs almost nothing to check: a stamp that differs (keys added
or deleted, a curve replaced by undo) makes that marker's row be read again. The add-on's own key
writes store their new rows directly. An edit that keeps the count (a key's type changed by hand)
is picked up by Refresh Gaps, which reads everything.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_TAKES = 8  # masks kept for this many takes (the oldest is dropped)


@dataclass
class Masks:
    """(markers, frames) rows, one per marker; ``stamps[m]`` identifies the keys row m came from."""

    start: int
    keyed: np.ndarray
    generated: np.ndarray
    stamps: list


_takes: dict[int, Masks] = {}


def stamp(curve) -> tuple[int, int]:
    return (0, 0) if curve is None else (curve.as_pointer(), len(curve.keyframe_points))


def get(uid: int, start: int, n_markers: int, n_frames: int) -> Masks:
    """The kept masks of take ``uid`` with this layout (empty rows, stamps unset, when new)."""
    masks = _takes.get(uid)
    if masks is None or masks.start != start or masks.keyed.shape != (n_markers, n_frames):
        masks = Masks(start, np.zeros((n_markers, n_frames), dtype=bool),
                      np.zeros((n_markers, n_frames), dtype=bool), [None] * n_markers)
        _takes.pop(uid, None)
        while len(_takes) >= MAX_TAKES:
            _takes.pop(next(iter(_takes)))
        _takes[uid] = masks
    return masks


def store_row(masks: Masks, marker: int, curve, keyed: np.ndarray, generated: np.ndarray) -> None:
    masks.keyed[marker] = keyed
    masks.generated[marker] = generated
    masks.stamps[marker] = stamp(curve)


def forget(uid: int) -> None:
    _takes.pop(uid, None)
