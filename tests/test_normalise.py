"""Body-frame normalisation: invariance to translation and heading, vertical axis detection."""
import numpy as np
import pytest

from core.markerset import CMU41
from core.normalise import (denormalise, frame_transforms, from_z_up, normalisation_set, normalise, to_z_up,
                            vertical_axis)


def _rotz(points, angle, shift):
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return points @ r.T + shift


@pytest.fixture
def body():
    rng = np.random.default_rng(1)
    pts = rng.normal(0, 300, (20, len(CMU41), 3))
    li, ri = CMU41.index("LFWT"), CMU41.index("RFWT")
    pts[:, li] += [150, 0, 0]  # left hip to +x, as a body would have
    pts[:, ri] -= [150, 0, 0]
    pts[..., 2] += 1000
    return pts


def test_normalised_features_ignore_translation_and_heading(body):
    visible = [n for n in CMU41 if not n.startswith("L") or n in ("LFWT", "LBWT", "LSHO")]
    nset = normalisation_set(CMU41, visible)
    c0, r0 = frame_transforms(body, nset)
    moved = _rotz(body, 1.1, np.array([500.0, -2000.0, 0.0]))
    c1, r1 = frame_transforms(moved, nset)
    assert np.allclose(normalise(body, c0, r0), normalise(moved, c1, r1), atol=1e-9)


def test_height_is_kept_and_denormalise_inverts(body):
    nset = normalisation_set(CMU41, CMU41)
    c, r = frame_transforms(body, nset)
    assert np.all(c[:, 2] == 0)
    n = normalise(body, c, r)
    assert np.allclose(n[..., 2], body[..., 2])
    assert np.allclose(denormalise(n, c, r), body)


def test_same_subset_defines_query_and_prior_frames():
    # The definition depends only on the visible names, not on label order.
    visible = ["C7", "LSHO", "RSHO", "LKNE"]
    a = normalisation_set(CMU41, visible)
    labels = list(reversed(CMU41))
    b = normalisation_set(labels, list(reversed(visible)))
    assert {CMU41[i] for i in a.centre} == {labels[i] for i in b.centre} == {"C7", "LSHO", "RSHO"}
    assert {(CMU41[x], CMU41[y]) for x, y in a.pairs} == {(labels[x], labels[y]) for x, y in b.pairs}
    assert a.pairs and not a.turn


def test_front_back_heading_when_no_left_right_pair():
    nset = normalisation_set(CMU41, ["CLAV", "C7", "LKNE"])
    assert nset.turn and len(nset.pairs) == 1


def test_vertical_axis_detected_for_y_up(body):
    assert vertical_axis(body, CMU41) == 2
    y_up = from_z_up(body, 1)  # Z-up data re-expressed with Y up
    assert vertical_axis(y_up, CMU41) == 1
    assert np.allclose(to_z_up(y_up, 1), body)
    assert vertical_axis(y_up[:, :2], ["a", "b"]) == 2  # no head/foot markers: Z-up assumed


def test_vertical_axis_of_real_takes(c3d41_dir):
    from core.c3d_io import read_c3d

    take = read_c3d(str(sorted(c3d41_dir.glob("*.c3d"))[0]))
    assert vertical_axis(take.positions, take.labels) == 2  # the c3d41 takes are Z-up
