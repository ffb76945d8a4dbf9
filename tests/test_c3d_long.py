"""Takes longer than the header's 16-bit frame count: written and read completely, every frame checked
against an independent reading of the data block (a few lines of struct/numpy below)."""
from __future__ import annotations

import struct

import numpy as np
import pytest

from conftest import data_dir
from core import C3DError, read_c3d, write_c3d
from core import c3d_format as fmt

N = 72_000  # ten minutes at 120 Hz


def independent_read(path):
    """Intel C3D data block -> (xyz (frames, points, 3) in file units, residual word (frames, points)).

    Deliberately separate from core: only the header, POINT:USED/SCALE/DATA_START from a plain walk of
    the parameter records, and the frame count from the data block's size (so no frame-count field
    is trusted)."""
    data = open(path, "rb").read()
    assert data[1] == 0x50
    start = (data[0] - 1) * 512
    assert data[start + 3] == 84, "Intel files only"
    pos, groups, point = start + 4, {}, {}
    while True:
        n, gid = struct.unpack_from("<bb", data, pos)
        if n == 0:
            break
        name = data[pos + 2:pos + 2 + abs(n)].decode()
        (offset,) = struct.unpack_from("<h", data, pos + 2 + abs(n))
        body = pos + 4 + abs(n)
        if gid < 0:
            groups[-gid] = name
        elif groups.get(gid) == "POINT" and name in ("USED", "SCALE", "DATA_START"):
            ptype, ndim = struct.unpack_from("<bB", data, body)
            point[name] = struct.unpack_from("<f" if ptype == 4 else "<H", data, body + 2 + ndim)[0]
        if offset == 0:
            break
        pos += 2 + abs(n) + offset
    used, scale = int(point["USED"]), point["SCALE"]
    analog = struct.unpack_from("<H", data, 4)[0]
    offset = (int(point["DATA_START"]) - 1) * 512
    word = 4 if scale < 0 else 2
    per_frame = 4 * used + analog
    frames = (len(data) - offset) // (per_frame * word)
    raw = np.frombuffer(data, "<f4" if scale < 0 else "<i2", frames * per_frame, offset).reshape(frames, per_frame)
    pts = raw[:, :4 * used].reshape(frames, used, 4).astype(np.float64)
    if scale > 0:
        pts[..., :3] *= scale
    return pts[..., :3], pts[..., 3]


@pytest.fixture(scope="module")
def long_take():
    """A real 120 Hz 41-marker take tiled to 72,000 frames, with gaps across the 65,535 boundary."""
    take = read_c3d(data_dir("c3d41") / "135_02.c3d")
    reps = -(-N // take.n_frames)
    positions = np.tile(take.positions, (reps, 1, 1))[:N]
    positions[65_500:65_600, 3] = np.nan
    positions[N - 10:, 7] = np.nan
    positions[:5, 0] = np.nan
    return take.with_positions(positions)


@pytest.fixture(scope="module")
def long_file(long_take, tmp_path_factory):
    path = tmp_path_factory.mktemp("long") / "long.c3d"
    write_c3d(long_take, path)  # template: 135_02.c3d (no analog data, so another length is fine)
    return path


def test_long_take_round_trip_every_frame(long_take, long_file):
    back = read_c3d(long_file)
    assert back.n_frames == N and back.labels == long_take.labels
    np.testing.assert_array_equal(back.missing, long_take.missing)
    np.testing.assert_array_equal(back.positions, long_take.positions)  # float32 source: exact
    xyz, word = independent_read(long_file)
    assert xyz.shape == (N, 41, 3)  # the data block holds every frame
    missing = (word < 0) | (xyz == 0).all(axis=2)
    np.testing.assert_array_equal(missing, back.missing)
    np.testing.assert_array_equal(xyz[~missing], back.positions[~missing])
    assert (xyz[missing] == 0).all() and (word[missing] == -1).all()


def test_long_file_carries_the_true_count(long_file):
    c3d = fmt.parse(long_file)
    assert c3d.n_frames == N
    header = np.frombuffer(c3d.header, "<u2")
    assert header[3] == 1 and header[4] == 65535  # 16-bit header range saturates
    assert c3d.param("POINT", "FRAMES").uints()[0] == 65535
    assert c3d.param("POINT", "LONG_FRAMES").floats()[0] == N
    start = c3d.param("TRIAL", "ACTUAL_START_FIELD").uints()
    end = c3d.param("TRIAL", "ACTUAL_END_FIELD").uints()
    assert start[0] + (start[1] << 16) == 1 and end[0] + (end[1] << 16) == N


@pytest.mark.slow
def test_ezc3d_reads_every_frame_of_our_long_file(long_take, long_file):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(long_file))
    points = c["data"]["points"]
    assert points.shape[2] == N
    xyz = np.moveaxis(points[:3], (0, 1, 2), (2, 1, 0))
    np.testing.assert_array_equal(np.isnan(xyz).any(axis=2), long_take.missing)
    observed = ~long_take.missing
    np.testing.assert_allclose(xyz[observed], long_take.positions[observed], rtol=1e-6)


def _rewrite_parameters(path, out, edit):
    """Copy a file with edited parameters (data block unchanged)."""
    c3d = fmt.parse(path)
    groups = c3d.groups
    edit(groups)
    section = fmt.serialize_parameters(groups)
    start = 2 + len(section) // 512
    groups["POINT"].params["DATA_START"] = fmt.int_param("DATA_START", [start])
    section = fmt.serialize_parameters(groups)
    header = bytearray(c3d.header)
    header[16:18] = struct.pack("<H", start)
    out.write_bytes(bytes(header) + section + c3d.buffer[c3d.data_offset:])


def test_count_from_data_block_size_when_only_65535_is_stored(long_file, tmp_path):
    def strip_long_fields(groups):
        del groups["POINT"].params["LONG_FRAMES"]
        del groups["TRIAL"]

    out = tmp_path / "no_long_fields.c3d"
    _rewrite_parameters(long_file, out, strip_long_fields)
    c3d = fmt.parse(out)
    assert c3d.n_frames == N and c3d.frame_count_source == "data block size"
    np.testing.assert_array_equal(read_c3d(out).positions, read_c3d(long_file).positions)


def test_truncated_long_file_is_refused(long_file, tmp_path):
    data = long_file.read_bytes()
    out = tmp_path / "cut.c3d"
    out.write_bytes(data[:len(data) - 100 * 41 * 16])
    with pytest.raises(C3DError, match="truncated"):
        read_c3d(out)


def test_template_less_long_write(long_take, tmp_path):
    take = long_take.with_positions(long_take.positions)
    take.source_path = None
    take.first_frame = 70_000  # a start past the 16-bit range too
    out = tmp_path / "plain.c3d"
    write_c3d(take, out)
    back = read_c3d(out)
    assert back.n_frames == N and back.first_frame == 70_000
    np.testing.assert_array_equal(back.positions, take.positions)


@pytest.mark.parametrize("name", ["c3d41/02_01.c3d", "formats/c3d_org/Sample01/Eb015pi.c3d",
                                  "formats/btk/ADemo1_rewrite_c3d_pc_integer.c3d"])
def test_independent_reader_agrees_on_real_files(name):
    """Float and integer storage, with analog samples interleaved."""
    folder, _, file = name.rpartition("/")
    path = data_dir(folder.split("/")[0]) / name.split("/", 1)[1]
    take = read_c3d(path)
    xyz, word = independent_read(path)
    xyz = xyz[:take.n_frames]
    missing = (word[:take.n_frames] < 0) | (xyz == 0).all(axis=2)
    np.testing.assert_array_equal(missing, take.missing)
    np.testing.assert_allclose(xyz[~missing], take.positions[~missing], rtol=1e-12)


def _one_marker(frames):
    from core import Take
    rng = np.random.default_rng(0)
    positions = rng.uniform(100, 200, (frames, 1, 3))
    return Take(["A"], positions, rate=120.0)


def test_exactly_65535_frames_and_zero_padding(tmp_path):
    """1 marker = 16 bytes a frame: the zero padding of the last block could pass for 31 frames."""
    take = _one_marker(65535)
    out = tmp_path / "max16.c3d"
    write_c3d(take, out)
    c3d = fmt.parse(out)
    assert c3d.n_frames == 65535 and c3d.param("POINT", "LONG_FRAMES").floats()[0] == 65535

    def strip_long_fields(groups):
        del groups["POINT"].params["LONG_FRAMES"]
        del groups["TRIAL"]

    bare = tmp_path / "bare.c3d"
    _rewrite_parameters(out, bare, strip_long_fields)
    assert (bare.stat().st_size - fmt.parse(bare).data_offset) % 512 == 0  # padded to whole blocks
    back = read_c3d(bare)
    assert back.n_frames == 65535  # the padding is not read as frames
    np.testing.assert_array_equal(back.positions, read_c3d(out).positions)
    # more frames than 16 bits, with no field saying so: the data block's size says it
    longer = _one_marker(65600)
    out2 = tmp_path / "longer.c3d"
    write_c3d(longer, out2)
    bare2 = tmp_path / "bare2.c3d"
    _rewrite_parameters(out2, bare2, strip_long_fields)
    assert read_c3d(bare2).n_frames == 65600
