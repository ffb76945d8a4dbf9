"""Up-axis detection (core.axes) on synthetic bodies and on every real take of ../shared/data."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import DATA, data_dir, data_files
from core.axes import AXES, detect_up_axis, parse_screen_axis, rotation_to_z_up, screen_hint, unit_vector
from core.c3d_io import read_c3d

LABELS = ["LFHD", "RFHD", "C7", "LFWT", "RFWT", "LKNE", "RKNE", "LTOE", "RTOE"]
# A standing body in a Z-up frame (mm): head at 1.7 m, feet on the floor at z = 0.
STANDING = np.array([[-80, 60, 1700], [80, 60, 1700], [0, -60, 1500], [-130, 60, 1000], [130, 60, 1000],
                     [-100, 60, 500], [100, 60, 500], [-100, 150, 0], [100, 150, 0]], dtype=float)


def walking(frames: int = 200, rng=None) -> np.ndarray:
    """The standing body walking along +X with some jitter: (frames, 9, 3), Z-up."""
    rng = np.random.default_rng(0) if rng is None else rng
    walk = np.zeros((frames, 1, 3))
    walk[:, 0, 0] = np.linspace(0, 3000, frames)
    return STANDING[None] + walk + rng.normal(0, 5, (frames, len(LABELS), 3))


def in_frame(positions: np.ndarray, up: str) -> np.ndarray:
    """Z-up positions expressed in a file whose up axis is ``up``."""
    return positions @ rotation_to_z_up(up)  # R is orthogonal: R.T maps Z-up back to the file


@pytest.mark.parametrize("axis", AXES)
def test_rotation_is_proper_and_takes_the_axis_to_z(axis):
    r = rotation_to_z_up(axis)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r @ unit_vector(axis), [0, 0, 1], atol=1e-12)


def test_y_up_rotation_is_blenders_quarter_turn_about_x():
    # (x, y, z) -> (x, -z, y): what Blender's axis_conversion(from_forward='-Z', from_up='Y') does.
    np.testing.assert_allclose(rotation_to_z_up("+Y") @ [1, 2, 3], [1, -3, 2], atol=1e-12)


@pytest.mark.parametrize("axis", AXES)
def test_a_walking_body_is_found_upright_in_every_orientation(axis):
    result = detect_up_axis(in_frame(walking(), axis), LABELS)
    assert (result.axis, result.cue, result.sure) == (axis, "labels", True)


def test_a_body_lying_on_the_floor_is_found_by_the_floor_not_by_head_above_feet():
    lying = STANDING[:, [2, 1, 0]].copy()  # head-to-feet along X, every marker 0-170 mm above the floor
    lying[:, 2] = np.linspace(0, 170, len(LABELS))
    lying[:, 0] += 1000.0  # feet 1 m from the origin: only the floor is at 0
    rolling = np.repeat(lying[None], 100, axis=0)
    rolling[:, :, 1] += np.linspace(0, 2000, 100)[:, None]
    rolling += np.random.default_rng(1).normal(0, 5, rolling.shape)
    assert detect_up_axis(in_frame(rolling, "+Y"), LABELS).axis == "+Y"
    # A hint agreeing with the labels keeps them (a treadmill whose belt is not at the origin).
    assert detect_up_axis(rolling, LABELS, hint="+X").axis == "+X"


def test_without_body_labels_the_hint_decides_then_the_spread():
    cloud = in_frame(walking() + [0.0, 1000.0, 0.0], "-Y")  # 1 m to the side: nothing else near 0
    names = [f"M{i}" for i in range(len(LABELS))]
    cloud += 500.0 * unit_vector("-Y")  # the floor 500 mm off the origin: no floor cue either
    assert detect_up_axis(cloud, names, hint="+X").axis == "+X"
    guess = detect_up_axis(cloud, names)
    assert (guess.axis, guess.cue, guess.sure) == ("-Y", "spread", False)


def test_without_feet_pelvis_or_floor_the_head_gives_the_spread_its_sign():
    """A body whose steadier end is its top (hands moving a lot below, head still) points up where
    the head markers are, not away from the steadier end."""
    rng = np.random.default_rng(0)
    frames = 200
    cloud = np.zeros((frames, 4, 3))
    cloud[:, 0] = [0.0, 0.0, 900.0]  # head, still
    cloud[:, 1] = [0.0, 0.0, 650.0]  # sternum
    cloud[:, 2, 2] = rng.uniform(0.0, 300.0, frames)  # hands sweeping low, so the low end is the unsteady one
    cloud[:, 3, 2] = rng.uniform(0.0, 300.0, frames)
    cloud[..., :2] += rng.normal(0.0, 30.0, (frames, 4, 2))
    cloud += 600.0 * unit_vector("-Z")  # floor far from the origin: no floor cue
    labels = ["HEAD1", "STERNUM", "HANDL", "HANDR"]
    assert detect_up_axis(cloud, labels).axis == "+Z"
    assert detect_up_axis(cloud, ["M1", "M2", "M3", "M4"]).axis == "-Z"  # without names: the old guess


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="hint"):
        detect_up_axis(walking(), LABELS, hint="up")
    with pytest.raises(ValueError, match="positions"):
        detect_up_axis(walking()[:, :3], LABELS)
    with pytest.raises(ValueError, match="up axis"):
        rotation_to_z_up("Y+")
    assert [parse_screen_axis(t) for t in ("+Z", " -y ", "x", "Z-", "")] == ["+Z", "-Y", "+X", None, None]


def test_no_data_gives_z_not_sure():
    result = detect_up_axis(np.full((10, 3, 3), np.nan), ["a", "b", "c"])
    assert (result.axis, result.sure) == ("+Z", False)
    for empty, labels in ((np.zeros((10, 0, 3)), []), (np.zeros((0, 2, 3)), ["LFHD", "LTOE"])):
        assert detect_up_axis(empty, labels).cue == "default"


# Independently known up axes: POINT:Y_SCREEN where the file has one that matches its floor, the
# data README (c3d41 Z-up, squat Y-up), otherwise the floor level (the lowest markers at ~0 mm).
KNOWN = {
    "real_gaps/squat.c3d": "+Y", "real_gaps/nick_freeform_001.c3d": "+Y",
    "other_sets/plugin_gait_fullbody/NexGen_test1.c3d": "+Y",
    "real_gaps/03_rolling.c3d": "+Z",  # Y_SCREEN says -Z, yet its floor is at z = 7 mm, body above
}
# Seated in a wheelchair: no feet, pelvis or floor; the spread axis X with the head markers on +X
# (head 250 mm above the sternum, 410 mm above the chair markers along X).
UNSURE = {"real_gaps/kinematics_racing_full.c3d": "+X"}


def _real_files():
    return [p for name in ("c3d41", "real_gaps", "other_sets", "gait_pig") for p in data_files(name)]


@pytest.mark.parametrize("path", _real_files() or [None], ids=lambda p: p.name if p else "no-data")
def test_every_real_take_gets_its_known_up_axis(path):
    if path is None:
        data_dir("real_gaps")
    key = str(path.relative_to(DATA))
    take = read_c3d(path)
    keep = ~take.unlabelled
    result = detect_up_axis(take.positions[:, keep], [l for l, k in zip(take.labels, keep) if k], screen_hint(path))
    if key in UNSURE:
        assert not result.sure and result.axis == UNSURE[key], result
        return
    assert result.sure, result
    assert result.axis == KNOWN.get(key, "+Z"), result


def test_squat_stands_on_z_after_the_rotation():
    path = data_dir("real_gaps") / "squat.c3d"
    take = read_c3d(path)
    result = detect_up_axis(take.positions, take.labels, screen_hint(path))
    upright = take.positions @ result.rotation.T
    extent = np.nanmedian(np.nanmax(upright, axis=1) - np.nanmin(upright, axis=1), axis=0)
    assert np.argmax(extent) == 2 and extent[2] > 1500  # 1.69 m tall on Z, under 1.1 m across
    low, high = np.nanpercentile(upright[..., 2], [0.1, 99.9])
    assert 0 < low < 100 and 1700 < high < 1900  # the 0.08-1.77 m, now as height


def test_screen_hint_reads_y_screen():
    rolling = data_dir("real_gaps") / "03_rolling.c3d"
    assert screen_hint(rolling) == "-Z"
    assert screen_hint(data_dir("real_gaps") / "squat.c3d") is None
    assert screen_hint(rolling.parent / "does_not_exist.c3d") is None
