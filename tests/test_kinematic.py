"""kinematic: a hidden segment swings about its joint relative to its parent, its geometry kept."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.fill import fill
from core.methods.kinematic import find_chain
from core.take import Take

LABELS = ["A1", "A2", "A3", "J", "B1", "B2", "B3"]


def _chain_take(frames=240, rate=60.0, parent_spin=0.4, child_spin=2.5):
    """Parent segment A1-A3 with joint marker J, child B1-B3 hinged at J; the parent turns and moves
    at constant rates, the child turns relative to it at a constant rate about a fixed axis through J."""
    t = np.arange(frames) / rate
    parent_shape = np.array([[0, 0, 0], [120, 0, 0], [0, 90, 0], [60, 40, 200]], float)  # A1-A3, J
    child_shape = np.array([[40, 0, 260], [0, 50, 300], [-30, -20, 380]], float) + [0, 0, 0]
    joint = parent_shape[3]
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    rp = Rotation.from_rotvec(parent_spin * t[:, None] * np.array([0, 0, 1.0])).as_matrix()
    tp = np.stack([100 + 300 * t, 50 * t, 900 + 0 * t], axis=1)
    rrel = Rotation.from_rotvec(child_spin * t[:, None] * axis).as_matrix()
    parent = parent_shape @ np.swapaxes(rp, 1, 2) + tp[:, None]
    local = (child_shape - joint) @ np.swapaxes(rrel, 1, 2) + joint  # in the parent's coordinates
    child = np.einsum("nij,nkj->nki", rp, local) + tp[:, None]
    return Take(list(LABELS), np.concatenate([parent, child], axis=1), rate)


def test_chain_links_the_child_to_the_parent():
    take = _chain_take()
    chain = find_chain(take)
    names = [tuple(take.labels[m] for m in members) for members in chain.segments]
    child = names.index(("J", "B1", "B2", "B3"))
    assert names[chain.parents[child]] == ("A1", "A2", "A3", "J")


@pytest.mark.parametrize("start, stop", [(60, 90), (50, 170)])  # 0.5 s and 2 s at 60 Hz
def test_constant_rate_swing_is_reproduced_exactly(start, stop):
    take = _chain_take()
    truth = take.positions.copy()
    positions = truth.copy()
    positions[start:stop, 4:7] = np.nan  # the child shows only its joint marker
    gapped = take.with_positions(positions)
    result = fill(gapped, method="kinematic")
    assert result.filled[start:stop, 4:7].all() and result.filled.sum() == 3 * (stop - start)
    assert np.abs(result.positions - truth).max() < 1e-6
    observed = ~np.isnan(positions)
    assert np.array_equal(result.positions[observed], positions[observed])  # observed untouched


def test_segment_lengths_kept_on_a_swing_a_chord_misses():
    take = _chain_take(child_spin=3.0)
    truth = take.positions.copy()
    positions = truth.copy()
    positions[40:160, 4:7] = np.nan
    gapped = take.with_positions(positions)
    length = np.linalg.norm(truth[:, 6] - truth[:, 3], axis=1)
    kinematic = fill(gapped, method="kinematic").positions
    linear = fill(gapped, method="linear").positions
    assert np.abs(np.linalg.norm(kinematic[:, 6] - kinematic[:, 3], axis=1) - length).max() < 1e-6
    assert np.abs(kinematic - truth).max() < 1e-6
    assert np.abs(linear - truth).max() > 50.0  # the chord (projected onto the lengths) is far off


def test_edge_gap_and_marker_on_no_segment_get_reasons():
    take = _chain_take()
    positions = take.positions.copy()
    positions[:30, 5] = np.nan
    result = fill(take.with_positions(positions), method="kinematic")
    assert not result.filled.any()
    assert "edge" in result.reports[0].reason
