"""A small, defensive numpy reader and writer of the C3D format (header, parameters, data block).

Why not ezc3d for the bulk work: measured here with ezc3d 1.7.2, reading a 72,000-frame 41-marker
take took 1.56 s and returned only 65,535 frames; writing it took 3.0 s and stored a stale frame
range (its reader then saw 65,535); and on corrupted files it can crash or hang (below). This module is pure
Python/numpy, so a malformed file can only raise: every offset and count is checked against the
file size before it is used, loops are bounded by the bytes they walk, and nothing is allocated
from an unchecked count. Failures raise ``C3DError("<file>: <problem>")``.

On the corrupt corpus of ``python -m core bench corrupt`` this reader neither crashed nor hung,
where bare ezc3d crashed (SIGSEGV) or hung on some files (figures in docs/robustness.md). A child
process would add 0.3-0.4 s to every read (Python start + numpy import) against ~1 ms in-process for a
343-frame take, so reads run in-process: nothing here can crash the interpreter.

Layout (C3D manual): 512-byte blocks. Block 1 is the header; the parameter section starts at the
block named by header byte 0 (byte 1 is the key 0x50) and its 4-byte preamble gives the processor
(84 Intel, 85 DEC, 86 MIPS/SGI). The data block starts at POINT:DATA_START (header word 9); each
frame holds ``points`` x (x, y, z, residual word) then ``analog`` samples, int16 when POINT:SCALE
> 0, float32 when < 0. Everything is converted to Intel byte order on parse; the writer always
writes Intel floats.
"""
from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field

import numpy as np

from .errors import C3DError

BLOCK = 512
INTEL, DEC, MIPS = 84, 85, 86
PROCESSORS = {INTEL: "Intel", DEC: "DEC", MIPS: "MIPS"}
CHAR, BYTE, INT, FLOAT = -1, 1, 2, 4
# Header byte ranges holding 32-bit floats (scale, frame rate, 18 event times); the rest is int16
# words except the bytes at 0-1, the event display flags and the event labels.
_HEADER_FLOATS = [12, 20] + list(range(304, 376, 4))
_HEADER_BYTES = {0, 1} | set(range(376, 394)) | set(range(396, 468))
MAX_LABELS_PER_PARAM = 255  # a dimension is one byte: LABELS holds 255, then LABELS2, LABELS3, ...


UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0}  # millimetres per unit
_UNIT_ALIASES = {
    "": "mm", "mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm", "millimetres": "mm",
    "cm": "cm", "centimeter": "cm", "centimeters": "cm", "centimetre": "cm", "centimetres": "cm",
    "m": "m", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
}


def normalise_units(units: str) -> str | None:
    """``"MM"`` -> ``"mm"``; None for units that are not a length we know (blank means mm)."""
    return _UNIT_ALIASES.get(units.strip().lower())


def _dec_to_ieee(raw: np.ndarray) -> np.ndarray:
    """DEC F-floats (as little-endian uint16 pairs, high word first) to IEEE float32 values."""
    words = raw.reshape(-1, 2).astype(np.uint32)
    bits = (words[:, 0] << 16) | words[:, 1]
    # Same bit layout as IEEE once the words are swapped; the exponent bias differs by 2.
    values = bits.view(np.float32) / np.float32(4.0)
    values[(bits & 0x7F800000) == 0] = 0.0  # DEC exponent 0 is zero (or reserved): no denormals
    return values


def _s8(byte: int) -> int:
    return byte - 256 if byte > 127 else byte


def _floats(buf, offset: int, count: int, processor: int) -> np.ndarray:
    """``count`` float32 values at ``offset`` in the file's processor format, as native float32."""
    if processor == MIPS:
        return np.frombuffer(buf, ">f4", count, offset).astype(np.float32)
    if processor == DEC:
        return _dec_to_ieee(np.frombuffer(buf, "<u2", 2 * count, offset).reshape(count, 2))
    return np.frombuffer(buf, "<f4", count, offset).astype(np.float32)


def _ints(buf, offset: int, count: int, processor: int) -> np.ndarray:
    return np.frombuffer(buf, ">i2" if processor == MIPS else "<i2", count, offset).astype(np.int16)


@dataclass
class Parameter:
    """One parameter; ``data`` is its value bytes in Intel order (column-major, as in the file)."""

    name: str
    type: int
    dims: tuple[int, ...]
    data: bytes
    description: bytes = b""
    locked: bool = False

    @property
    def count(self) -> int:
        return math.prod(self.dims)

    def ints(self) -> np.ndarray:
        if self.type == INT:
            return np.frombuffer(self.data, "<i2").astype(np.int64)
        if self.type == BYTE:
            return np.frombuffer(self.data, "u1").astype(np.int64)
        if self.type == FLOAT:
            return self.floats().astype(np.int64)
        raise TypeError(f"parameter {self.name} is text")

    def uints(self) -> np.ndarray:
        """Integer values read as unsigned 16-bit (counts such as POINT:FRAMES go up to 65535)."""
        if self.type == INT:
            return np.frombuffer(self.data, "<u2").astype(np.int64)
        return self.ints()

    def floats(self) -> np.ndarray:
        if self.type == FLOAT:
            return np.frombuffer(self.data, "<f4").astype(np.float64)
        if self.type in (INT, BYTE):
            return self.ints().astype(np.float64)
        raise TypeError(f"parameter {self.name} is text")

    def strings(self) -> list[str]:
        """Text values: the first dimension is the string length, the rest index the strings."""
        if self.type != CHAR:
            raise TypeError(f"parameter {self.name} is not text")
        if not self.dims:
            return [self.data.decode("latin-1").strip(" \x00")]
        width = self.dims[0]
        n = math.prod(self.dims[1:])
        if width == 0:
            return [""] * n
        return [self.data[i * width:(i + 1) * width].decode("latin-1").strip(" \x00") for i in range(n)]

    def string(self) -> str:
        values = self.strings()
        return values[0] if values else ""


@dataclass
class Group:
    id: int
    name: str
    description: bytes = b""
    locked: bool = False
    params: dict[str, Parameter] = field(default_factory=dict)


@dataclass
class C3DFile:
    """A parsed C3D file: Intel-order header and parameters, and the layout of its data block."""

    path: str
    buffer: bytes
    processor: int
    header: bytes  # 512 bytes, converted to Intel order
    groups: dict[str, Group]
    n_points: int
    analog_per_frame: int  # analog samples stored per point frame (channels x subframes)
    first_frame: int  # 1-based, as stored
    n_frames: int
    scale: float  # POINT:SCALE (negative: float storage)
    rate: float
    data_offset: int  # byte offset of the data block
    frame_count_source: str  # which field gave n_frames (for diagnostics)
    # (byte offset, group) of the data blocks other groups keep after the point data (ROTATION...)
    other_blocks: tuple[tuple[int, str], ...] = ()
    # the parameter section ended (a record offset of 0) where another record follows: what comes
    # after was not read (other readers, ezc3d among them, read on)
    ended_early: bool = False

    @property
    def is_float(self) -> bool:
        return self.scale < 0

    @property
    def values_per_frame(self) -> int:
        return 4 * self.n_points + self.analog_per_frame

    def param(self, group: str, name: str) -> Parameter | None:
        g = self.groups.get(group)
        return g.params.get(name) if g else None

    def point_strings(self, base: str) -> list[str]:
        """POINT:<base>, <base>2, <base>3... (LABELS, DESCRIPTIONS) joined: 255 strings each at most."""
        point = self.groups.get("POINT")
        out: list[str] = []
        for k in range(1, 1000):
            param = point.params.get(base if k == 1 else f"{base}{k}") if point else None
            if param is None or param.type != CHAR:
                break
            out.extend(param.strings())
        return out

    def point_labels(self) -> list[str]:
        """One label per point as stored (spaces and NULs trimmed at the ends only; an inner NUL
        is kept, so the label round-trips). Points without a label get a visible ``*<index>``."""
        labels = self.point_strings("LABELS")[:self.n_points]
        labels.extend(f"*{i}" for i in range(len(labels), self.n_points))
        return labels

    def point_units(self) -> tuple[str, str]:
        """(``mm``/``cm``/``m``, the POINT:UNITS text as stored); other units raise ``C3DError``."""
        param = self.param("POINT", "UNITS")
        raw = param.string() if param is not None and param.type == CHAR else ""
        units = normalise_units(raw)
        if units is None:
            raise _fail(self.path, f"unsupported point units {raw!r} (expected mm, cm or m)")
        return units, raw

    def frame_values(self) -> np.ndarray:
        """The data block as (frames, values_per_frame), native dtype (float32 or int16), no copy for Intel."""
        count = self.n_frames * self.values_per_frame
        if self.is_float:
            values = _floats(self.buffer, self.data_offset, count, self.processor)
        else:
            values = _ints(self.buffer, self.data_offset, count, self.processor)
        return values.reshape(self.n_frames, self.values_per_frame)

    def raw_points(self) -> np.ndarray:
        """(frames, points, 4): x, y, z as stored (in POINT:UNITS) and the residual word, with as few
        copies as possible: a float32 view of the file's bytes for Intel/MIPS float files; float64
        for DEC and integer files (integer x, y, z multiplied by POINT:SCALE in double precision)."""
        shape = (self.n_frames, self.n_points, 4)
        if self.n_points == 0:
            return np.zeros(shape)
        if self.is_float and self.processor != DEC:
            dtype = ">f4" if self.processor == MIPS else "<f4"
            raw = np.frombuffer(self.buffer, dtype, self.n_frames * self.values_per_frame, self.data_offset)
            return raw.reshape(self.n_frames, self.values_per_frame)[:, :4 * self.n_points].reshape(shape)
        values = self.frame_values()[:, :4 * self.n_points].reshape(shape).astype(np.float64)
        if not self.is_float:
            values[..., :3] *= self.scale
        return values

    def point_values(self) -> np.ndarray:
        """``raw_points`` as a float64 array."""
        return self.raw_points().astype(np.float64)

    def analog_values(self) -> np.ndarray:
        """(frames, analog_per_frame) raw analog samples as stored (float32 or int16)."""
        return np.ascontiguousarray(self.frame_values()[:, 4 * self.n_points:])


def _fail(path: str, problem: str) -> C3DError:
    return C3DError(f"{path}: {problem}")


def _read_bytes(path: str) -> bytes:
    try:
        info = os.stat(path)
        if stat.S_ISDIR(info.st_mode):
            raise _fail(path, "is a directory, not a C3D file")
        if not stat.S_ISREG(info.st_mode):  # a pipe or device could block or never end
            raise _fail(path, "is not a regular file")
        with open(path, "rb") as handle:
            return handle.read()
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except PermissionError:
        raise _fail(path, "permission denied") from None
    except IsADirectoryError:
        raise _fail(path, "is a directory, not a C3D file") from None
    except OSError as error:
        raise _fail(path, f"cannot read ({error.strerror or error})") from None


def _intel_header(buf: bytes, processor: int) -> bytes:
    head = bytearray(buf[:BLOCK])
    if processor == INTEL:
        return bytes(head)
    for offset in _HEADER_FLOATS:
        head[offset:offset + 4] = _floats(buf, offset, 1, processor).astype("<f4").tobytes()
    if processor == MIPS:
        floats = {o + k for o in _HEADER_FLOATS for k in range(4)}
        for offset in range(2, BLOCK, 2):
            if offset not in floats and offset not in _HEADER_BYTES:
                head[offset:offset + 2] = buf[offset:offset + 2][::-1]
    return bytes(head)


def _parameter_record(path: str, buf: bytes, body: int, name: str, locked: bool, processor: int
                      ) -> tuple[Parameter, int]:
    """The parameter whose type byte is at ``body``, and the offset just past its description."""
    end = len(buf)
    if body + 2 > end:
        raise _fail(path, f"parameter {name!r} truncated")
    ptype = _s8(buf[body])
    if ptype not in (CHAR, BYTE, INT, FLOAT):
        raise _fail(path, f"parameter {name!r} has unknown type {ptype}")
    n_dims = buf[body + 1]
    if body + 2 + n_dims > end:
        raise _fail(path, f"parameter {name!r} truncated")
    dims = tuple(int(d) for d in buf[body + 2:body + 2 + n_dims])
    count = math.prod(dims)  # exact: a corrupt 255-dimension record must not wrap around
    data_pos = body + 2 + n_dims
    size = count * abs(ptype)
    if data_pos + size + 1 > end:
        raise _fail(path, f"parameter {name!r} ({size} bytes) runs past the end of the file")
    if ptype == INT:
        data = _ints(buf, data_pos, count, processor).astype("<i2").tobytes()
    elif ptype == FLOAT:
        data = _floats(buf, data_pos, count, processor).astype("<f4").tobytes()
    else:
        data = bytes(buf[data_pos:data_pos + size])
    desc_len = buf[data_pos + size]
    desc = bytes(buf[data_pos + size + 1:data_pos + size + 1 + desc_len])
    return Parameter(name, ptype, dims, data, desc, locked), data_pos + size + 1 + desc_len


def _record_name(path: str, buf: bytes, pos: int) -> tuple[str, bool, int, int]:
    """(name, locked, group id, offset of the next-record word) of the record at ``pos``."""
    n_chars = _s8(buf[pos])
    group_id = _s8(buf[pos + 1])
    name_end = pos + 2 + abs(n_chars)
    if name_end + 2 > len(buf):
        raise _fail(path, f"parameter section truncated at byte {pos}")
    raw_name = bytes(buf[pos + 2:name_end])
    if not all(32 <= b < 127 for b in raw_name):
        raise _fail(path, f"unreadable parameter name at byte {pos} (corrupt parameter section)")
    return raw_name.decode("ascii").strip(), n_chars < 0, group_id, name_end  # case kept for write-back


def _parse_parameters(path: str, buf: bytes, start: int, processor: int) -> tuple[dict[str, Group], bool]:
    """Walk the parameter records from ``start`` (after the 4-byte preamble) to the end marker;
    the groups, and whether another record followed the end marker (``C3DFile.ended_early``)."""
    end = len(buf)
    blocks = buf[start - 2]
    # the declared section end; a record whose "next" offset leaves it falls back to its natural end
    # (the c3d.org SGI sample stores one offset in the wrong byte order)
    section_end = start - 4 + blocks * BLOCK if blocks and start - 4 + blocks * BLOCK <= end else end
    pos, ended_early = start, False
    groups_by_id: dict[int, Group] = {}
    pending: list[tuple[int, Parameter]] = []
    for _ in range(100_000):  # each record advances pos by at least 4 bytes; this only bounds a loop
        if pos + 2 > end:
            break  # ran off the file without an end marker: accept what was read (seen in real files)
        if _s8(buf[pos]) == 0 or _s8(buf[pos + 1]) == 0:
            break
        name, locked, group_id, offset_pos = _record_name(path, buf, pos)
        next_offset = int(_ints(buf, offset_pos, 1, processor)[0])
        body = offset_pos + 2
        if group_id < 0:
            if body + 1 > end:
                raise _fail(path, f"parameter section truncated in group {name!r}")
            desc_len = buf[body]
            natural = body + 1 + desc_len
            # a second record for the same group id: keep the first (as other readers do)
            groups_by_id.setdefault(-group_id, Group(-group_id, name, bytes(buf[body + 1:natural]), locked))
        else:
            param, natural = _parameter_record(path, buf, body, name, locked, processor)
            pending.append((group_id, param))
        if next_offset == 0:
            ended_early = _record_follows(buf, natural, section_end)
            break
        if next_offset < 0:
            raise _fail(path, f"parameter {name!r} points backwards (offset {next_offset})")
        pos = offset_pos + next_offset
        if pos + 2 > section_end and natural + 2 <= section_end:
            pos = natural
    else:
        raise _fail(path, "parameter section does not end")
    groups: dict[str, Group] = {}
    for group in groups_by_id.values():
        groups.setdefault(group.name.upper(), group)
    for group_id, param in pending:
        group = groups_by_id.get(group_id)
        if group is None:
            raise _fail(path, f"parameter {param.name!r} belongs to a missing group {group_id}")
        group.params.setdefault(param.name.upper(), param)
    return groups, ended_early


def _record_follows(buf: bytes, pos: int, section_end: int) -> bool:
    """True when a plausible parameter or group record (a name of printable characters) starts at
    ``pos`` inside the section: the end marker before it cut the section short."""
    if pos + 4 > section_end:
        return False
    n_chars, group_id = abs(_s8(buf[pos])), _s8(buf[pos + 1])
    name = bytes(buf[pos + 2:pos + 2 + n_chars])
    return (n_chars > 0 and group_id != 0 and pos + 4 + n_chars <= section_end
            and all(48 <= b < 91 or b == 95 for b in name))


def _trial_frame(group: Group | None, name: str) -> int | None:
    """TRIAL:ACTUAL_*_FIELD as written by Vicon: two unsigned 16-bit words, low word first."""
    if group is None or name not in group.params:
        return None
    param = group.params[name]
    if param.type not in (INT, BYTE, FLOAT) or param.count < 1:
        return None
    words = param.uints() if param.type == INT else param.ints()
    value = int(words[0]) + (int(words[1]) << 16 if len(words) > 1 else 0)
    return value


def _frames_in_data(buf: bytes, data_offset: int, data_end: int, frame_bytes: int) -> int:
    """Frames held by a data block whose count no field could store. The last block is padded
    with zeros by writers: all-zero frames that fit in that padding are not counted."""
    available = (data_end - data_offset) // frame_bytes
    blocks = -(-(data_end - data_offset) // BLOCK)
    fewest = ((blocks - 1) * BLOCK) // frame_bytes + 1  # the fewest frames that need this many blocks
    n = available
    while n > fewest and not any(buf[data_offset + (n - 1) * frame_bytes:data_offset + n * frame_bytes]):
        n -= 1
    return n


def _analog_from_parameters(groups: dict[str, Group], rate: float, fallback: int) -> int:
    """ANALOG:USED x samples per point frame (ANALOG:RATE / POINT:RATE), or ``fallback``."""
    analog = groups.get("ANALOG")
    if analog is None or "USED" not in analog.params:
        return fallback
    used = analog.params["USED"]
    if used.type == CHAR or used.count < 1:
        return fallback
    channels = int(used.uints()[0])
    if channels == 0:
        return 0
    arate = analog.params.get("RATE")
    if arate is None or arate.type == CHAR or arate.count < 1:
        return fallback
    ratio = float(arate.floats()[0]) / rate
    if not np.isfinite(ratio) or ratio < 0.5 or abs(ratio - round(ratio)) > 1e-3:
        return fallback
    return channels * int(round(ratio))


class _Fields:
    """The header words and POINT parameters ``parse`` reads, with the checks each read needs."""

    def __init__(self, header: bytes, groups: dict[str, Group]) -> None:
        self.header, self.groups = header, groups
        point = groups.get("POINT")
        self.point = point.params if point else {}

    def word(self, index: int) -> int:
        """1-based header word, unsigned."""
        return int(np.frombuffer(self.header, "<u2", 1, 2 * (index - 1))[0])

    def header_float(self, offset: int) -> float:
        return float(np.frombuffer(self.header, "<f4", 1, offset)[0])

    def point_value(self, name: str, unsigned: bool = False) -> float | None:
        param = self.point.get(name)
        if param is None or param.type == CHAR or param.count < 1:
            return None
        return float((param.uints() if unsigned else param.floats())[0])


def _scale_and_rate(path: str, fields: _Fields) -> tuple[float, float]:
    """POINT:SCALE and POINT:RATE (the parameters when usable, else the header's)."""
    scale = fields.header_float(12)
    pscale = fields.point_value("SCALE")
    if pscale is not None and np.isfinite(pscale) and pscale != 0:
        scale = pscale
    if not np.isfinite(scale) or scale == 0:
        declared = max(fields.word(2), int(fields.point_value("USED", unsigned=True) or 0))
        if declared:  # the sign of the scale says how the points are stored: no guess
            stored = f"{pscale:g}, header scale {scale:g}" if pscale is not None else f"{scale:g}"
            raise _fail(path, f"invalid POINT:SCALE ({stored}) for {declared} points")
        scale = -1.0  # no points: the storage only matters for analog samples
    rate = fields.header_float(20)
    prate = fields.point_value("RATE")
    if prate is not None and np.isfinite(prate) and prate > 0:
        rate = prate
    if not np.isfinite(rate) or rate <= 0 or rate > 1e6:
        raise _fail(path, f"invalid frame rate {rate}")
    return scale, rate


def _data_offset(path: str, fields: _Fields, size: int, param_start: int) -> int:
    data_start = fields.word(9)
    pstart = fields.point_value("DATA_START", unsigned=True)
    if pstart is not None and pstart > 0:
        data_start = int(pstart)
    offset = (data_start - 1) * BLOCK
    if data_start < 2 or offset > size:
        raise _fail(path, f"data block {data_start} is outside the file ({size} bytes)")
    if param_start <= offset < param_start + 4:
        raise _fail(path, f"data block {data_start} overlaps the parameter section")
    return offset


@dataclass(frozen=True)
class _FrameClaim:
    count: int
    source: str
    saturated: bool  # a 16-bit 65535 that may stand for more: the data block's size decides
    trial_start: int | None


def _frame_claim(path: str, fields: _Fields) -> _FrameClaim:
    """The claimed frame count: 16-bit header, POINT:FRAMES (int16 or float), POINT:LONG_FRAMES, or
    TRIAL:ACTUAL_START/END_FIELD (32-bit). Longer claims win; a saturated 65535 with more data
    present means the writer could not say, so the data block's size decides (``_data_layout``)."""
    first, last = fields.word(4), fields.word(5)
    trial = fields.groups.get("TRIAL")
    t_start, t_end = _trial_frame(trial, "ACTUAL_START_FIELD"), _trial_frame(trial, "ACTUAL_END_FIELD")
    trial_count = t_end - t_start + 1 if t_start is not None and t_end is not None and t_end >= t_start > 0 else None
    candidates: list[tuple[int, str]] = []
    long_frames = fields.point_value("LONG_FRAMES")
    if long_frames is not None and np.isfinite(long_frames) and long_frames > 0:
        candidates.append((int(long_frames), "POINT:LONG_FRAMES"))
    if trial_count is not None and trial_count > 65535:
        candidates.append((trial_count, "TRIAL:ACTUAL_START/END_FIELD"))
    frames = fields.point.get("FRAMES")
    if frames is not None and frames.type != CHAR and frames.count >= 1:
        value = frames.floats()[0] if frames.type == FLOAT else frames.uints()[0]
        if np.isfinite(value) and value >= 0:
            candidates.append((int(value), "POINT:FRAMES"))
    if last >= first:
        candidates.append((last - first + 1, "header"))
    if not candidates:
        raise _fail(path, f"no frame count (header frames {first}..{last}, no POINT:FRAMES)")
    long_claims = [c for c in candidates if c[0] > 65535]
    if long_claims:
        count, source = max(long_claims, key=lambda c: c[0])
    else:  # ordinary files: POINT:FRAMES if present, else the header
        count, source = next((c for c in candidates if c[1] == "POINT:FRAMES"), candidates[-1])
    saturated = count == 65535 and 65535 not in (trial_count, long_frames)
    return _FrameClaim(count, source, saturated, t_start)


def _other_block_candidates(groups: dict[str, Group], data_offset: int, size: int) -> list[tuple[str, list[int]]]:
    """(group, possible byte offsets) of the data blocks other groups declare (``ROTATION:DATA_START``).

    Only groups that hold data count: a USED of 0 (ezc3d writes an empty ROTATION group) has none,
    whatever its pointer says. The pointer is a 16-bit block number that wraps in long files
    (ezc3d stores block 92,256 as 26,720), so every value + k x 65,536 blocks inside the file, past
    the point data start, is a candidate; ``_data_layout`` keeps the first one past the point data."""
    found = []
    for name, group in groups.items():
        param = group.params.get("DATA_START")
        if name == "POINT" or param is None or param.type != INT or param.count != 1:
            continue
        used = group.params.get("USED")
        if used is not None and used.type != CHAR and used.count >= 1 and int(used.uints()[0]) == 0:
            continue
        block = int(param.uints()[0])
        offsets = [(block - 1 + k * 65536) * BLOCK for k in range(size // (65536 * BLOCK) + 2)]
        offsets = [offset for offset in offsets if data_offset < offset < size]
        if block > 0 and offsets:
            found.append((name, offsets))
    return found


def _other_blocks(candidates: list[tuple[str, list[int]]], point_end: int) -> tuple[tuple[int, str], ...]:
    """The other data blocks consistent with point data ending at ``point_end``, sorted by offset."""
    chosen = []
    for name, offsets in candidates:
        fitting = [offset for offset in offsets if offset >= point_end]
        if fitting:
            chosen.append((fitting[0], name))
    return tuple(sorted(chosen))


def _layouts(fields: _Fields, rate: float) -> list[tuple[int, int, str]]:
    """The frame layouts (points, analog samples per frame) the file declares: the header's words
    2-3, and the parameters' POINT:USED and ANALOG:USED x ANALOG:RATE / POINT:RATE if different."""
    layouts = [(fields.word(2), fields.word(3), "header")]
    used = fields.point_value("USED", unsigned=True)
    points = int(used) if used is not None else fields.word(2)
    param_layout = (points, _analog_from_parameters(fields.groups, rate, fields.word(3)))
    if param_layout != layouts[0][:2]:
        layouts.append(param_layout + ("parameters",))
    return layouts


@dataclass(frozen=True)
class _Layout:
    n_points: int
    analog_per_frame: int
    n_frames: int
    source: str
    other_blocks: tuple[tuple[int, str], ...]


def _data_layout(path: str, buf: bytes, fields: _Fields, scale: float, rate: float, data_offset: int,
                 claim: _FrameClaim) -> _Layout:
    """The layout whose frames fit the data block; when header and parameters disagree and both
    fit, the file is ambiguous and refused. The point data end where another group's block starts."""
    size = len(buf)
    word = 4 if scale < 0 else 2
    others = _other_block_candidates(fields.groups, data_offset, size)
    fitting, problems = [], []
    for n_points, analog_per_frame, _ in _layouts(fields, rate):
        frame_bytes = (4 * n_points + analog_per_frame) * word
        least = 65535 if claim.saturated else claim.count  # frames the point data hold at least
        blocks = _other_blocks(others, data_offset + least * frame_bytes)
        data_end = min([size] + [offset for offset, _ in blocks])
        available = (data_end - data_offset) // frame_bytes if frame_bytes else 0
        n_frames, source = claim.count, claim.source
        if claim.saturated and available > 65535:
            n_frames, source = _frames_in_data(buf, data_offset, data_end, frame_bytes), "data block size"
        if frame_bytes and n_frames > available:
            problems.append(f"data block holds {available} frames but {source} says {n_frames} (file truncated?)")
            continue
        fitting.append(_Layout(n_points, analog_per_frame, n_frames, source, blocks))
    if not fitting:
        raise _fail(path, problems[0])
    if len(fitting) > 1:
        one, two = fitting
        raise _fail(path, f"header says {one.n_points} points and {one.analog_per_frame} analog samples per "
                          f"frame, parameters say {two.n_points} and {two.analog_per_frame}: cannot tell which is right")
    return fitting[0]


def _preamble(path: str, buf: bytes) -> tuple[int, int]:
    """(processor, byte offset of the parameter section) after the checks every C3D file passes."""
    size = len(buf)
    if size == 0:
        raise _fail(path, "empty file")
    if size < 2 * BLOCK:
        raise _fail(path, f"too small to be a C3D file ({size} bytes)")
    if buf[1] != 0x50:
        raise _fail(path, f"not a C3D file (header key 0x{buf[1]:02x}, expected 0x50)")
    param_block = buf[0]
    param_start = (param_block - 1) * BLOCK
    if param_block < 2 or param_start + 4 > size:
        raise _fail(path, f"parameter section pointer {param_block} is outside the file")
    processor = buf[param_start + 3]
    if processor not in PROCESSORS:
        raise _fail(path, f"unknown processor type {processor} (expected 84, 85 or 86)")
    return processor, param_start


def parse(path: str | os.PathLike, buffer: bytes | None = None) -> C3DFile:
    """Parse and validate a C3D file's header and parameters; the data block is decoded on demand.
    With ``buffer``, parse those bytes (``path`` only names them in messages)."""
    path = os.fspath(path)
    buf = _read_bytes(path) if buffer is None else buffer
    processor, param_start = _preamble(path, buf)
    header = _intel_header(buf, processor)
    groups, ended_early = _parse_parameters(path, buf, param_start + 4, processor)
    fields = _Fields(header, groups)
    scale, rate = _scale_and_rate(path, fields)
    data_offset = _data_offset(path, fields, len(buf), param_start)
    claim = _frame_claim(path, fields)
    layout = _data_layout(path, buf, fields, scale, rate, data_offset, claim)
    first, t_start = fields.word(4), claim.trial_start
    first_frame = first
    if t_start is not None and t_start > 0 and (first == 0 or t_start > 65535 or t_start == first):
        first_frame = t_start
    return C3DFile(path, buf, processor, header, groups, layout.n_points, layout.analog_per_frame, first_frame,
                   layout.n_frames, scale, rate, data_offset, layout.source, layout.other_blocks, ended_early)


# ---------------------------------------------------------------------------------------------
# Writing


def char_param(name: str, strings: list[str], description: str = "", width: int | None = None) -> Parameter:
    encoded = [s.encode("latin-1", "replace") for s in strings]
    width = max([width or 0] + [len(s) for s in encoded]) or 1
    data = b"".join(s.ljust(width) for s in encoded)
    dims = (width, len(strings)) if len(strings) != 1 or width == 0 else (width,)
    if len(strings) == 0:
        dims = (width, 0)
    return Parameter(name, CHAR, dims, data, description.encode("latin-1"))


def int_param(name: str, values, description: str = "", scalar: bool = False) -> Parameter:
    values = np.asarray(values, dtype=np.int64).ravel()
    data = (values & 0xFFFF).astype("<u2").tobytes()
    return Parameter(name, INT, () if scalar else (len(values),), data, description.encode("latin-1"))


def float_param(name: str, values, description: str = "", scalar: bool = False) -> Parameter:
    values = np.asarray(values, dtype=np.float64).ravel()
    return Parameter(name, FLOAT, () if scalar else (len(values),), values.astype("<f4").tobytes(),
                     description.encode("latin-1"))


def serialize_parameters(groups: dict[str, Group]) -> bytes:
    """The parameter section (Intel), padded to whole blocks, with its 4-byte preamble."""
    records: list[bytes] = []
    for group in groups.values():
        records.append(_record(group.name, -group.id, group.locked,
                               bytes([len(group.description[:255])]) + group.description[:255]))
        for param in group.params.values():
            if len(param.dims) > 7 or any(d > 255 or d < 0 for d in param.dims):
                raise ValueError(f"parameter {group.name}:{param.name} dimensions {param.dims} do not fit C3D")
            desc = param.description[:255]
            body = (np.int8(param.type).tobytes() + bytes([len(param.dims)]) + bytes(param.dims)
                    + param.data + bytes([len(desc)]) + desc)
            records.append(_record(param.name, group.id, param.locked, body))
    # the last record's offset is 0: the end of the section
    if records:
        last = records[-1]
        n = abs(_s8(last[0]))
        records[-1] = last[:2 + n] + b"\x00\x00" + last[4 + n:]
    section = b"".join(records)
    total = 4 + len(section)
    blocks = -(-total // BLOCK)
    if blocks > 255:
        raise ValueError(f"parameter section of {blocks} blocks exceeds the 255 a C3D header can address")
    return bytes([1, 0x50, blocks, INTEL]) + section + bytes(blocks * BLOCK - total)


def _record(name: str, group_id: int, locked: bool, body: bytes) -> bytes:
    raw = name.encode("latin-1")[:127]
    n = -len(raw) if locked else len(raw)
    if len(body) + 2 > 32767:
        raise ValueError(f"parameter {name} is too large for C3D ({len(body)} bytes)")
    return np.int8(n).tobytes() + np.int8(group_id).tobytes() + raw + np.int16(len(body) + 2).astype("<i2").tobytes() + body


@dataclass(frozen=True)
class HeaderFields:
    """What the writer sets in the header block (the rest comes from the template)."""

    n_points: int
    analog_per_frame: int
    first_frame: int
    n_frames: int
    scale: float
    data_start: int
    analog_subframes: int
    rate: float


def build_header(template: bytes | None, fields: HeaderFields) -> bytes:
    """An Intel header block; events and other fields come from ``template`` (already Intel)."""
    n_points, analog_per_frame, first_frame = fields.n_points, fields.analog_per_frame, fields.first_frame
    n_frames, scale, data_start, rate = fields.n_frames, fields.scale, fields.data_start, fields.rate
    analog_subframes = fields.analog_subframes
    head = bytearray(template if template is not None else bytes(BLOCK))
    if template is None:
        head[294:296] = np.uint16(0).astype("<u2").tobytes()
        head[298:300] = np.uint16(0x3039).astype("<u2").tobytes()
        head[10:12] = np.uint16(10).astype("<u2").tobytes()  # max interpolation gap (informative)
    last = min(first_frame + n_frames - 1, 65535) if n_frames else first_frame
    words = {2: n_points, 3: analog_per_frame, 4: min(first_frame, 65535), 5: max(last, 0), 9: data_start,
             10: analog_subframes}
    head[0] = 2
    head[1] = 0x50
    for index, value in words.items():
        head[2 * (index - 1):2 * index] = np.uint16(value & 0xFFFF).astype("<u2").tobytes()
    head[12:16] = np.float32(scale).astype("<f4").tobytes()
    head[20:24] = np.float32(rate).astype("<f4").tobytes()
    return bytes(head)
