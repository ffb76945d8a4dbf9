"""write_c3d: round trips of every real take, what survives from the template, safety of the write."""
from __future__ import annotations

import os

import numpy as np
import pytest

from conftest import data_dir, data_files
from core import C3DError, Take, read_c3d, write_c3d
from core import c3d_format as fmt

ezc3d = pytest.importorskip("ezc3d")

REAL = data_files("c3d41") + data_files("real_gaps")
# parameters the writer sets on purpose (everything else must come through unchanged)
REWRITTEN = {("POINT", "DATA_START"), ("POINT", "SCALE"), ("POINT", "FRAMES"), ("POINT", "USED"),
             ("POINT", "RATE")}


def _params(c):
    return {(g, p): v for g, group in c["parameters"].items() for p, v in group.items() if p != "__METADATA__"}


def _assert_same_take(a: Take, b: Take):
    assert b.labels == a.labels and b.original_labels == a.original_labels
    assert b.rate == a.rate and b.units == a.units and b.first_frame == a.first_frame
    np.testing.assert_array_equal(b.missing, a.missing)
    observed = ~a.missing
    np.testing.assert_allclose(b.positions[observed], a.positions[observed], rtol=2 ** -23, atol=1e-9)
    np.testing.assert_array_equal(b.unlabelled, a.unlabelled)


@pytest.mark.parametrize("path", REAL, ids=lambda p: p.name)
def test_round_trip_keeps_take_parameters_and_analogs(path, tmp_path):
    take = read_c3d(path)
    out = tmp_path / path.name
    write_c3d(take, out)
    again = read_c3d(out)
    _assert_same_take(take, again)
    # observed values are the float32 values of the source file: bit-identical for float sources
    if fmt.parse(path).is_float:
        np.testing.assert_array_equal(again.positions, take.positions)
    src, dst = ezc3d.c3d(str(path)), ezc3d.c3d(str(out))
    assert sorted(src["parameters"]) == sorted(dst["parameters"])
    before, after = _params(src), _params(dst)
    assert set(before) <= set(after)
    for key, param in before.items():
        if key in REWRITTEN:
            continue
        value, other = np.asarray(param["value"]), np.asarray(after[key]["value"])
        if value.dtype.kind in "fc":
            np.testing.assert_allclose(other, value, rtol=1e-7, err_msg=str(key))
        else:
            np.testing.assert_array_equal(other, value, err_msg=str(key))
    np.testing.assert_array_equal(dst["data"]["analogs"], src["data"]["analogs"])
    # residual words come through for observed samples; missing ones are -1 in the file
    res_src = src["data"]["meta_points"]["residuals"][0]
    res_dst = dst["data"]["meta_points"]["residuals"][0]
    observed = ~take.missing.T
    np.testing.assert_allclose(res_dst[observed], res_src[observed], atol=1e-6)
    assert (res_dst[~observed] == -1).all()
    assert dst["header"]["events"]["size"] == src["header"]["events"]["size"]


def test_missing_samples_are_zero_with_residual_minus_one(tmp_path):
    rng = np.random.default_rng(1)
    positions = rng.normal(0, 500, (50, 4, 3))
    positions[10:20, 1] = np.nan
    positions[0, 3] = np.nan
    take = Take(["A", "B", "C", "D"], positions, rate=100.0)
    out = tmp_path / "synthetic.c3d"
    write_c3d(take, out)
    c3d = fmt.parse(out)
    raw = c3d.point_values()
    assert np.isfinite(raw).all()  # never NaN in the file
    missing = take.missing
    assert (raw[missing][:, :3] == 0).all() and (raw[missing][:, 3] == -1).all()
    assert (raw[~missing][:, 3] == 0).all()
    np.testing.assert_array_equal(raw[..., :3][~missing], positions[~missing].astype(np.float32))
    back = read_c3d(out)
    np.testing.assert_array_equal(back.missing, missing)
    # ezc3d reads our template-less file the same way
    c = ezc3d.c3d(str(out))
    xyz = np.moveaxis(c["data"]["points"][:3], (0, 1, 2), (2, 1, 0))
    np.testing.assert_array_equal(np.isnan(xyz).any(axis=2), missing)
    np.testing.assert_allclose(xyz[~missing], back.positions[~missing])
    assert list(c["parameters"]["POINT"]["LABELS"]["value"]) == ["A", "B", "C", "D"]


def test_filled_samples_get_residual_zero_and_keep_other_words(tmp_path):
    path = data_dir("real_gaps") / "squat.c3d"
    take = read_c3d(path)
    positions = take.positions.copy()
    gap = np.argwhere(take.missing)[0]
    positions[gap[0], gap[1]] = [1.0, 2.0, 3.0]  # a "fill"
    out = tmp_path / "filled.c3d"
    write_c3d(take.with_positions(positions), out)
    again = read_c3d(out)
    np.testing.assert_array_equal(again.positions[gap[0], gap[1]], [1.0, 2.0, 3.0])
    assert again.missing.sum() == take.missing.sum() - 1
    raw = fmt.parse(out).point_values()
    assert raw[gap[0], gap[1], 3] == 0


def test_never_replaces_existing_files_unless_asked(tmp_path):
    path = data_dir("c3d41") / "02_01.c3d"
    take = read_c3d(path)
    copy = tmp_path / "02_01.c3d"
    copy.write_bytes(path.read_bytes())
    take = read_c3d(copy)
    before = copy.read_bytes()
    with pytest.raises(C3DError, match="source file"):
        write_c3d(take, copy)
    other = tmp_path / "other.c3d"
    other.write_bytes(b"keep me")
    with pytest.raises(C3DError, match="exists"):
        write_c3d(take, other)
    assert copy.read_bytes() == before and other.read_bytes() == b"keep me"
    write_c3d(take, other, overwrite=True)
    _assert_same_take(take, read_c3d(other))
    # overwriting the input itself works when asked, and the template is read before the replace
    write_c3d(take, copy, overwrite=True)
    _assert_same_take(take, read_c3d(copy))
    assert sorted(os.listdir(tmp_path)) == ["02_01.c3d", "other.c3d"]  # no temporary files left


def test_failed_write_leaves_target_untouched(tmp_path):
    take = Take(["A"], np.full((3, 1, 3), np.inf), rate=60.0)
    target = tmp_path / "t.c3d"
    target.write_bytes(b"old")
    with pytest.raises(C3DError, match=str(target)):
        write_c3d(take, target, overwrite=True)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["t.c3d"]
    with pytest.raises(C3DError, match="does not exist"):
        write_c3d(Take(["A"], np.zeros((3, 1, 3)), rate=60.0), tmp_path / "no" / "t.c3d")


def test_template_must_fit(tmp_path):
    """A template with analog data and another frame count cannot be kept aligned: refused."""
    path = data_dir("formats") / "c3d_org" / "Sample01" / "Eb015pr.c3d"
    take = read_c3d(path)
    short = take.with_positions(take.positions[:100])
    with pytest.raises(C3DError, match="analog"):
        write_c3d(short, tmp_path / "short.c3d")
    missing_template = take.with_positions(take.positions)
    missing_template.source_path = str(tmp_path / "gone.c3d")
    with pytest.raises(C3DError, match="template"):
        write_c3d(missing_template, tmp_path / "x.c3d")
    # an explicit template that fits is used
    short.source_path = None
    write_c3d(short, tmp_path / "plain.c3d")
    assert read_c3d(tmp_path / "plain.c3d").n_frames == 100


def test_integer_source_is_written_as_float(tmp_path):
    path = data_dir("formats") / "c3d_org" / "Sample01" / "Eb015pi.c3d"
    assert not fmt.parse(path).is_float
    take = read_c3d(path)
    out = tmp_path / "f.c3d"
    write_c3d(take, out)
    written = fmt.parse(out)
    assert written.is_float and written.processor == fmt.INTEL
    _assert_same_take(take, read_c3d(out))
    src, dst = ezc3d.c3d(str(path)), ezc3d.c3d(str(out))
    np.testing.assert_allclose(dst["data"]["analogs"], src["data"]["analogs"], rtol=1e-6)


@pytest.mark.parametrize("name", ["dec_real.c3d", "sgi_int.c3d"])
def test_dec_and_sgi_sources_convert_to_intel(tmp_path, name):
    path = data_dir("formats") / "c3d_org" / "Sample02" / name
    take = read_c3d(path)
    out = tmp_path / name
    write_c3d(take, out)
    _assert_same_take(take, read_c3d(out))
    src, dst = fmt.parse(path), fmt.parse(out)
    assert sorted(dst.groups) == sorted(src.groups)
    np.testing.assert_allclose(dst.analog_values(), src.analog_values().astype(np.float32))
    ezc3d.c3d(str(out))  # ezc3d cannot read SGI files, but reads our Intel copy


@pytest.mark.parametrize("path", data_files("formats"), ids=lambda p: p.name)
def test_format_files_round_trip(path, tmp_path):
    """Every odd file of the formats corpus that loads also writes back with its analogs and groups."""
    take = read_c3d(path)
    out = tmp_path / "out.c3d"
    write_c3d(take, out)
    _assert_same_take(take, read_c3d(out))
    src, dst = fmt.parse(path), fmt.parse(out)
    assert list(dst.groups) == list(src.groups)
    for name, group in src.groups.items():
        assert set(group.params) <= set(dst.groups[name].params)
    analog = src.analog_values()
    if not src.is_float and (src.param("ANALOG", "FORMAT") is not None
                             and src.param("ANALOG", "FORMAT").string().upper() == "UNSIGNED"):
        analog = analog.view(np.uint16)
    np.testing.assert_array_equal(dst.analog_values(), analog.astype(np.float32))
    # another reader takes our copy, even of the files it refuses in their original form
    c = ezc3d.c3d(str(out))
    xyz = np.moveaxis(c["data"]["points"][:3], (0, 1, 2), (2, 1, 0))
    np.testing.assert_array_equal(np.isnan(xyz).any(axis=2), take.missing)
    factor = {"mm": 1.0, "cm": 10.0, "m": 1000.0}[take.units]
    np.testing.assert_allclose(xyz[~take.missing] * factor, take.positions[~take.missing], rtol=1e-6)


def test_rotation_data_block_survives(tmp_path):
    """C3DRotationExample keeps 21 4x4 rotations per frame in a ROTATION data block of its own."""
    path = data_dir("formats") / "c3d_org" / "others" / "C3DRotationExample.c3d"
    out = tmp_path / "rot.c3d"
    write_c3d(read_c3d(path), out)
    src, dst = ezc3d.c3d(str(path)), ezc3d.c3d(str(out))
    assert dst["data"]["rotations"].shape == src["data"]["rotations"].shape == (4, 4, 21, 340)
    np.testing.assert_array_equal(dst["data"]["rotations"], src["data"]["rotations"])


def test_explicit_template_for_a_new_take(tmp_path):
    path = data_dir("c3d41") / "01_01.c3d"
    source = read_c3d(path)
    fresh = Take(list(source.labels), source.positions.copy(), rate=source.rate, first_frame=source.first_frame,
                 original_labels=list(source.original_labels))
    assert fresh.source_path is None
    out = tmp_path / "templated.c3d"
    write_c3d(fresh, out, template=path)
    src, dst = fmt.parse(path), fmt.parse(out)
    assert list(dst.groups) == list(src.groups)
    assert dst.param("SUBJECTS", "NAMES").strings() == src.param("SUBJECTS", "NAMES").strings()
    _assert_same_take(source, read_c3d(out))
    with pytest.raises(C3DError, match="first frame"):
        bad = fresh.with_positions(fresh.positions)
        bad.first_frame = -1
        write_c3d(bad, tmp_path / "neg.c3d")


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.integers(0, 40), markers=st.integers(0, 6), units=st.sampled_from(["mm", "cm", "m"]),
       first=st.integers(0, 100_000), rate=st.sampled_from([24.0, 100.0, 120.0, 175.0, 1000.0]),
       seed=st.integers(0, 2 ** 16))
def test_synthetic_round_trip_property(tmp_path, frames, markers, units, first, rate, seed):
    """Any take (empty, no markers, gaps anywhere, large first frames, any units) reads back as
    written, to float32 precision."""
    rng = np.random.default_rng(seed)
    positions = rng.normal(0, 1000, (frames, markers, 3))
    positions[rng.random((frames, markers)) < 0.3] = np.nan
    take = Take([f"M{i}" for i in range(markers)], positions, rate=rate, first_frame=first, units=units)
    out = tmp_path / f"p{seed}_{frames}_{markers}.c3d"
    write_c3d(take, out, overwrite=True)
    back = read_c3d(out)
    assert back.n_frames == frames and back.labels == take.labels and back.first_frame == first
    assert back.rate == pytest.approx(rate) and back.units == units
    np.testing.assert_array_equal(back.missing, take.missing)
    observed = ~take.missing
    np.testing.assert_allclose(back.positions[observed], positions[observed], rtol=2e-7, atol=1e-9)
