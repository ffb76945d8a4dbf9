"""Rigid Body with donors chosen by hand (``donor_labels``): the animator's selected markers."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir
from core.c3d_io import read_c3d
from core.fill import fill
from core.gaps import find_gaps


@pytest.fixture(scope="module")
def take():
    return read_c3d(data_dir("c3d41") / "02_01.c3d")


def holed(take, label="LELB", start=100, stop=140):
    positions = take.positions.copy()
    positions[start:stop, take.index(label)] = np.nan
    return take.with_positions(positions)


def test_chosen_donors_are_the_ones_used(take):
    hole = holed(take)
    gaps = [g for g in find_gaps(hole.missing) if hole.labels[g.marker] == "LELB"]
    mates = fill(hole, gaps, method="rigid", donor_labels=["LSHO", "LUPA", "LFRM"])
    far = fill(hole, gaps, method="rigid", donor_labels=["RANK", "RHEE", "RTOE"])
    m = take.index("LELB")
    truth = take.positions[100:140, m]
    err = lambda r: float(np.linalg.norm(r.positions[100:140, m] - truth, axis=1).mean())
    assert mates.filled[100:140, m].all() and far.filled[100:140, m].all()
    # The right foot does not carry the left elbow: 2.1 mm against 20.2 mm (53 mm before core's
    # plausibility projection pulled the far fill back onto the learned distance ranges).
    assert err(mates) < 10 and err(far) > 5 * err(mates)


def test_too_few_or_unknown_donors(take):
    hole = holed(take)
    gaps = [g for g in find_gaps(hole.missing) if hole.labels[g.marker] == "LELB"]
    result = fill(hole, gaps, method="rigid", donor_labels=["LSHO", "LUPA"])
    assert not result.filled.any()
    assert "chosen donor" in result.unfilled[0].reason
    with pytest.raises(ValueError, match="NOPE"):
        fill(hole, gaps, method="rigid", donor_labels=["LSHO", "LUPA", "NOPE"])
