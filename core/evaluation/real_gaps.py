"""Plausibility of fills of real takes with real gaps (no ground truth): rigid-pair distances kept."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..fill import fill
from ..gaps import find_gaps
from ..take import Take
from .common import BesideCheckout

RIGID_STD_MM = 5.0  # the yardstick's rigid pairs: distance std at most this where both are seen
SHORT_GAP_SECONDS = 2.0
REAL_GAPS_FOLDER = BesideCheckout("../shared/data/real_gaps")


def plausibility(take: Take, positions: np.ndarray, filled: np.ndarray) -> dict:
    """Plausibility of a fill of a real take (no ground truth).

    Rigid pairs: labelled marker pairs whose distance varies by at most ``RIGID_STD_MM`` where both are
    observed in ``take``. Deviation: |distance - its observed mean| at every frame where one of the
    pair is filled and both have a value. Returns the 95th percentile and maximum of the deviations
    (mm), and the share (%) of missing samples filled, overall and in interior gaps of at most
    ``SHORT_GAP_SECONDS``.
    """
    from ..segments import find_segments, pair_distances

    rigid = find_segments(take, RIGID_STD_MM, RIGID_STD_MM)
    d = pair_distances(positions, rigid.pairs)
    touched = filled[:, rigid.pairs[:, 0]] | filled[:, rigid.pairs[:, 1]]
    deviation = np.abs(d - rigid.mean)[touched & np.isfinite(d)]
    missing = take.missing
    short = np.zeros(missing.shape, dtype=bool)
    for gap in find_gaps(missing):
        if not gap.is_edge and gap.length <= SHORT_GAP_SECONDS * take.rate:
            short[gap.start:gap.stop, gap.marker] = True
    share = lambda mask: float(100.0 * filled[mask].mean()) if mask.any() else None  # noqa: E731
    return {
        "p95_deviation_mm": float(np.percentile(deviation, 95)) if deviation.size else None,
        "max_deviation_mm": float(deviation.max()) if deviation.size else None,
        "checked_samples": int(deviation.size),
        "filled_percent": share(missing),
        "short_interior_filled_percent": share(short),
        "missing_samples": int(missing.sum()),
        "short_interior_samples": int(short.sum()),
    }


def evaluate_real(paths: Sequence[str | Path], methods: Sequence[str],
                  progress: Callable[[str], None] | None = None, **options) -> dict:
    """``plausibility`` of every method's fill (no prior, default options) on every take of ``paths``."""
    from ..c3d_io import read_c3d

    rows = []
    for path in paths:
        take = read_c3d(str(path))
        for method in methods:
            began = time.perf_counter()
            result = fill(take, method=method, **options)
            seconds = time.perf_counter() - began
            row = {"file": Path(path).name, "method": method, "seconds": seconds,
                   "low_confidence_gaps": sum(bool(r.info.get("low_confidence")) for r in result.reports),
                   **plausibility(take, result.positions, result.filled)}
            rows.append(row)
            if progress:
                progress(f"{row['file']} {method}: p95 {row['p95_deviation_mm']} mm, filled "
                         f"{row['filled_percent']} %, short interior {row['short_interior_filled_percent']} % "
                         f"({seconds:.1f} s)")
    return {"rows": rows, "rigid_std_mm": RIGID_STD_MM, "short_gap_seconds": SHORT_GAP_SECONDS}
