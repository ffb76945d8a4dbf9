"""Read a C3D file into a ``Take`` and write a ``Take`` back, keeping everything else the file held.

``read_c3d(path) -> Take`` and ``write_c3d(take, path, *, overwrite=False, template=None)``.

Conventions (DESIGN §2):
- Labels: the clean label is the part after the last ``:`` (subject prefix stripped); the file's
  label is kept in ``Take.original_labels`` and written back. Unlabelled virtual points (``*0``,
  ``*1``...) and empty labels are kept and flagged in ``Take.unlabelled``. A clean label seen again
  gets a visible suffix: the second ``LFHD`` becomes ``LFHD#2``, the third ``LFHD#3``. More than
  255 points use ``POINT:LABELS2``, ``LABELS3``...
- Units ``mm``, ``cm``, ``m`` (any case; blank means mm) become millimetres on read and go back to
  the take's units on write.
- A sample is missing (NaN) when its residual word is negative or its x, y, z are all exactly zero.
- Writing: the template (``template=`` or the take's ``source_path``) gives the header events and
  every parameter group, and its analog samples (and other data blocks such as ROTATION) are
  copied unchanged; the point data are replaced. The parameters the writer sets: POINT:USED,
  FRAMES, LONG_FRAMES, SCALE, RATE, DATA_START, UNITS and LABELS/DESCRIPTIONS (only where they
  changed), TRIAL:ACTUAL_START/END_FIELD, and ANALOG:RATE when a template with analog data lacks it.
  The output is always Intel float32 (integer sources are promoted: their int16 * scale values are
  exact in float32 to within float32 rounding). Missing samples are written as x = y = z = 0 with
  residual word -1; observed samples keep the template's residual/camera word where the template
  observed them too, and get 0 (the usual "interpolated" residual) where the template had a gap.
  65,535 frames or more: POINT:FRAMES and the header saturate at 65,535 (ezc3d refuses the float
  POINT:FRAMES that c3d.org allows), POINT:LONG_FRAMES and TRIAL:ACTUAL_START_FIELD /
  ACTUAL_END_FIELD (32-bit, Vicon's convention) carry the true range.
- The write goes to a temporary file in the target folder (fsynced), then ``os.replace``; an
  existing file (the input included) is never replaced unless ``overwrite=True``.
- A template with analog (or ROTATION) data and another frame count than the take is refused:
  those samples could not stay aligned. An observed sample exactly at (0, 0, 0) reads back as
  missing: that is the all-zero convention.
- Reading and writing are pure numpy, in-process (``core.c3d_format`` says why, with the measured
  figures); ezc3d is not needed at run time, only in the tests as an independent reader.
"""
from __future__ import annotations

import os
import re
import tempfile

import numpy as np

from . import c3d_format as fmt
from .errors import C3DError
from .take import Take

UNIT_SCALE = fmt.UNIT_SCALE
normalise_units = fmt.normalise_units
_UNLABELLED = re.compile(r"\*\d*")


def clean_labels(original: list[str]) -> tuple[list[str], np.ndarray]:
    """Clean, unique labels and the unlabelled flags for a file's point labels (see module doc)."""
    clean, unlabelled = [], np.zeros(len(original), dtype=bool)
    for i, label in enumerate(original):
        name = label.rsplit(":", 1)[-1].strip()
        if not name:
            name = f"*{i}"  # nameless point: treated like the unlabelled virtual points
        unlabelled[i] = bool(_UNLABELLED.fullmatch(name))
        clean.append(name)
    seen: dict[str, int] = {}
    taken = set(clean)
    for i, name in enumerate(clean):
        if name not in seen:
            seen[name] = 1
            continue
        k = seen[name] + 1
        while f"{name}#{k}" in taken:
            k += 1
        seen[name] = k
        clean[i] = f"{name}#{k}"
        taken.add(clean[i])
    return clean, unlabelled


def read_c3d(path: str | os.PathLike) -> Take:
    """Read the marker trajectories of a C3D file (millimetres, NaN = missing)."""
    path = os.fspath(path)
    try:
        c3d = fmt.parse(path)
        units, _ = c3d.point_units()
        raw = c3d.raw_points()
    except C3DError:
        raise
    except (ValueError, TypeError, IndexError, OverflowError, MemoryError) as error:  # defensive: one line
        raise C3DError(f"{path}: malformed C3D file ({type(error).__name__}: {error})") from None
    # Per-component passes over (frames, points) planes: much faster than reductions over axis 2.
    x, y, z, word = raw[..., 0], raw[..., 1], raw[..., 2], raw[..., 3]
    with np.errstate(invalid="ignore"):
        missing = (word < 0) | ((x == 0) & (y == 0) & (z == 0))
        missing |= ~(np.isfinite(x) & np.isfinite(y) & np.isfinite(z))
    xyz = np.empty(raw.shape[:2] + (3,), dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf bit patterns become missing below
        xyz[...] = raw[..., :3]
        if units != "mm":
            xyz *= UNIT_SCALE[units]
    xyz[missing] = np.nan
    original = c3d.point_labels()
    labels, unlabelled = clean_labels(original)
    return Take(
        labels=labels,
        positions=xyz,
        rate=c3d.rate,
        first_frame=int(c3d.first_frame),
        units=units,
        original_labels=original,
        unlabelled=unlabelled,
        source_path=os.path.abspath(path),
    )


# ---------------------------------------------------------------------------------------------
# Writing


def _set(group: fmt.Group, param: fmt.Parameter) -> None:
    """Replace or add a parameter, keeping an existing one's description and lock."""
    old = group.params.get(param.name.upper())
    if old is not None:
        param.description = old.description or param.description
        param.locked = old.locked
    group.params[param.name.upper()] = param


def _copy_groups(groups: dict[str, fmt.Group]) -> dict[str, fmt.Group]:
    return {name: fmt.Group(g.id, g.name, g.description, g.locked, dict(g.params)) for name, g in groups.items()}


def _group(groups: dict[str, fmt.Group], name: str) -> fmt.Group:
    if name not in groups:
        used = {g.id for g in groups.values()}
        gid = next(i for i in range(1, 128) if i not in used)
        groups[name] = fmt.Group(gid, name)
    return groups[name]


def _chunked_char(group: fmt.Group, base: str, values: list[str]) -> None:
    """Write BASE, BASE2, BASE3... with at most 255 strings each, removing stale chunks."""
    for name in [n for n in group.params if re.fullmatch(rf"{base}\d*", n)]:
        del group.params[name]
    chunks = [values[i:i + fmt.MAX_LABELS_PER_PARAM] for i in range(0, len(values), fmt.MAX_LABELS_PER_PARAM)] or [[]]
    for k, chunk in enumerate(chunks, start=1):
        param = fmt.char_param(base if k == 1 else f"{base}{k}", chunk)
        param.dims = (param.dims[0], len(chunk))  # always a matrix: one string per point
        group.params[param.name.upper()] = param


def _check_take(take: Take, path: str) -> None:
    if take.units not in UNIT_SCALE:
        raise C3DError(f"{path}: cannot write units {take.units!r} (expected mm, cm or m)")
    if len(take.original_labels) != take.n_markers:
        raise C3DError(f"{path}: {len(take.original_labels)} original labels for {take.n_markers} markers")
    if not (np.isfinite(take.rate) and take.rate > 0):
        raise C3DError(f"{path}: invalid frame rate {take.rate}")
    if not 0 <= int(take.first_frame) < 2 ** 31:
        raise C3DError(f"{path}: first frame {take.first_frame} cannot be stored")
    if take.n_markers > 65535:
        raise C3DError(f"{path}: {take.n_markers} markers do not fit a C3D header")


def same_file(a: str, b: str | None) -> bool:
    """True when a and b name the same file (by inode where both exist, else by absolute path)."""
    if not b:
        return False
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def write_c3d(take: Take, path: str | os.PathLike, *, overwrite: bool = False,
              template: str | os.PathLike | None = None) -> None:
    """Write ``take`` to ``path`` (see the module doc for what is kept and how)."""
    path = os.fspath(path)
    out = os.path.abspath(path)
    template_path = os.fspath(template) if template is not None else take.source_path
    if os.path.isdir(out):
        raise C3DError(f"{path}: is a directory")
    if os.path.exists(out) and not overwrite:
        what = "is the take's source file" if same_file(out, take.source_path) else "exists"
        raise C3DError(f"{path}: {what}; not replaced (pass overwrite=True to replace it)")
    folder = os.path.dirname(out)
    if not os.path.isdir(folder):
        raise C3DError(f"{path}: folder {folder} does not exist")
    _check_take(take, path)

    source = None
    if template_path is not None:
        if not os.path.exists(template_path):
            raise C3DError(f"{path}: template {template_path} not found "
                           "(set take.source_path = None to write without a template)")
        source = fmt.parse(template_path)
    try:
        blob = _encode(take, source, path)
    except C3DError:
        raise
    except (ValueError, TypeError, OverflowError) as error:
        raise C3DError(f"{path}: cannot write ({error})") from None

    try:
        handle, temp = tempfile.mkstemp(prefix=f".{os.path.basename(out)}.", suffix=".tmp", dir=folder)
    except OSError as error:
        raise C3DError(f"{path}: cannot write in {folder} ({error.strerror or error})") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            for part in blob:
                stream.write(part)
            stream.flush()
            os.fsync(stream.fileno())  # the bytes are on disk before the name points at them (~30 ms)
        os.replace(temp, out)
    except OSError as error:
        try:
            os.unlink(temp)
        except OSError:
            pass
        raise C3DError(f"{path}: cannot write ({error.strerror or error})") from None


def _encode(take: Take, source: fmt.C3DFile | None, path: str) -> list:
    """Header, parameter section and data block of the output file, as byte-like parts."""
    n, m = take.n_frames, take.n_markers
    factor = UNIT_SCALE[take.units]
    analog_per_frame, analog_subframes, analog = 0, 1, None
    if source is not None and source.analog_per_frame:
        if source.n_frames != n:
            raise C3DError(f"{path}: the take has {n} frames but its template {source.path} has "
                           f"{source.n_frames}: its analog data cannot be kept aligned")
        analog_per_frame = source.analog_per_frame
        analog = source.analog_values()
        if not source.is_float:
            fmt_param = source.param("ANALOG", "FORMAT")
            if fmt_param is not None and fmt_param.type == fmt.CHAR and fmt_param.string().upper() == "UNSIGNED":
                analog = analog.view(np.uint16)
        analog_subframes = int(np.frombuffer(source.header, "<u2", 1, 18)[0]) or 1

    # Point block: x, y, z in the take's units, then the residual/camera word.
    values = np.zeros((n, 4 * m + analog_per_frame), dtype="<f4")
    points = values[:, :4 * m].reshape(n, m, 4)
    pos = take.positions
    nan = np.isnan(pos[..., 0]), np.isnan(pos[..., 1]), np.isnan(pos[..., 2])
    missing = nan[0] | nan[1] | nan[2]
    if (missing & ~(nan[0] & nan[1] & nan[2])).any():
        f, k = np.argwhere(missing & ~(nan[0] & nan[1] & nan[2]))[0]
        raise C3DError(f"{path}: sample {f} of {take.labels[k]} has some but not all coordinates missing")
    xyz = points[..., :3]
    with np.errstate(invalid="ignore", over="ignore"):
        xyz[...] = pos / factor if factor != 1.0 else pos
        too_big = np.isinf(xyz[..., 0] + xyz[..., 1] + xyz[..., 2]).any()
    if too_big:  # inf input, or too large for float32
        raise C3DError(f"{path}: positions are infinite or too large for float32")
    xyz[missing] = 0.0
    words = points[..., 3]
    words[missing] = -1.0
    scale = -0.1
    if source is not None:
        scale = -abs(source.scale) if source.scale else -0.1
        if source.n_frames == n and source.n_points:
            _keep_residual_words(take, source, words, missing)
    if analog is not None:
        values[:, 4 * m:] = analog

    groups = _copy_groups(source.groups) if source is not None else {}
    point = _group(groups, "POINT")
    _set(point, fmt.int_param("USED", [m]))
    # POINT:FRAMES is 16-bit (ezc3d refuses a float FRAMES, though c3d.org allows it): past 65535
    # it saturates and the true count goes in POINT:LONG_FRAMES (Vicon writes it always) and TRIAL.
    _set(point, fmt.int_param("FRAMES", [min(n, 65535)]))
    if n >= 65535 or "LONG_FRAMES" in point.params:
        _set(point, fmt.float_param("LONG_FRAMES", [n]))
    _set(point, fmt.float_param("SCALE", [scale]))
    _set(point, fmt.float_param("RATE", [take.rate]))
    old_units = point.params.get("UNITS")
    if old_units is None or old_units.type != fmt.CHAR or normalise_units(old_units.string()) != take.units:
        _set(point, fmt.char_param("UNITS", [take.units]))
    old_labels = source.point_strings("LABELS")[:source.n_points] if source is not None else []
    if old_labels != list(take.original_labels):
        _chunked_char(point, "LABELS", list(take.original_labels))
        old_desc = source.point_strings("DESCRIPTIONS") if source is not None else []
        by_label = dict(zip(old_labels, old_desc))
        _chunked_char(point, "DESCRIPTIONS", [by_label.get(label, "") for label in take.original_labels])
    first = int(take.first_frame)
    trial = groups.get("TRIAL")
    if trial is not None or n >= 65535 or first > 65535:
        trial = _group(groups, "TRIAL")
        last = first + n - 1
        _set(trial, fmt.int_param("ACTUAL_START_FIELD", [first & 0xFFFF, first >> 16]))
        _set(trial, fmt.int_param("ACTUAL_END_FIELD", [last & 0xFFFF, last >> 16]))
    analog_group = groups.get("ANALOG")
    if analog_per_frame and analog_group is not None and "RATE" not in analog_group.params:
        # without ANALOG:RATE other readers (ezc3d) misplace every frame after the first: add it
        used = analog_group.params.get("USED")
        channels = int(used.uints()[0]) if used is not None and used.type == fmt.INT and used.count else 0
        if channels and analog_per_frame % channels == 0:
            _set(analog_group, fmt.float_param("RATE", [take.rate * (analog_per_frame // channels)]))
    if source is None:
        analog_group = _group(groups, "ANALOG")
        _set(analog_group, fmt.int_param("USED", [0]))
        _set(analog_group, fmt.float_param("RATE", [take.rate]))

    _set(point, fmt.int_param("DATA_START", [0]))
    extras = _extra_blocks(source, path, n) if source is not None else []
    empty = groups.get("ROTATION")
    if n > 65535 and empty is not None and "ROTATION" not in {name for name, _ in extras}:
        # ezc3d stops at 65,535 frames in any file with a ROTATION group; this one holds no data
        del groups["ROTATION"]
    for group, _ in extras:
        _set(groups[group], fmt.int_param("DATA_START", [0]))
    section = fmt.serialize_parameters(groups)
    data_start = 2 + len(section) // fmt.BLOCK
    _set(point, fmt.int_param("DATA_START", [data_start]))
    pad = (-values.nbytes) % fmt.BLOCK
    block = data_start + (values.nbytes + pad) // fmt.BLOCK
    tail: list = []
    for group, segment in extras:  # other data blocks (e.g. ROTATION) follow the point data
        _set(groups[group], fmt.int_param("DATA_START", [block]))
        tail += [segment, bytes((-len(segment)) % fmt.BLOCK)]
        block += -(-len(segment) // fmt.BLOCK)
    # past block 65,535 a pointer wraps (16 bits), as ezc3d writes it; the reader recognises it
    kept = {name for name, _ in extras} | {"POINT"}
    for name, group in groups.items():  # an empty group's pointer (ezc3d's ROTATION): past the data
        old = group.params.get("DATA_START")
        if name not in kept and old is not None and old.type == fmt.INT and old.count == 1:
            _set(group, fmt.int_param("DATA_START", [block], scalar=not old.dims))
    section = fmt.serialize_parameters(groups)
    header = fmt.build_header(source.header if source is not None else None, n_points=m,
                              analog_per_frame=analog_per_frame, first_frame=first, n_frames=n, scale=scale,
                              data_start=data_start, analog_subframes=analog_subframes, rate=take.rate)
    data = memoryview(values.reshape(-1)).cast("B") if values.size else b""
    return [header, section, data, bytes(pad)] + tail


def _extra_blocks(source: fmt.C3DFile, path: str, n: int) -> list[tuple[str, bytes]]:
    """Data blocks of other groups (``ROTATION:DATA_START``...) after the point data, copied as-is.

    Each runs to the next such block or the end of the file; they hold per-frame data, so the
    take must keep the template's frame count."""
    starts = list(source.other_blocks)
    if not starts:
        return []
    if source.n_frames != n:
        names = ", ".join(name for _, name in starts)
        raise C3DError(f"{path}: the take has {n} frames but its template {source.path} has "
                       f"{source.n_frames}: its {names} data cannot be kept aligned")
    ends = [offset for offset, _ in starts[1:]] + [len(source.buffer)]
    return [(name, bytes(source.buffer[offset:end])) for (offset, name), end in zip(starts, ends)]


def _keep_residual_words(take: Take, source: fmt.C3DFile, words: np.ndarray, missing: np.ndarray) -> None:
    """Carry the template's residual/camera words over for samples both files observe."""
    src_labels = source.point_labels()
    positions_of: dict[str, list[int]] = {}
    for j, label in enumerate(src_labels):
        positions_of.setdefault(label, []).append(j)
    take_idx, src_idx = [], []
    for i, label in enumerate(take.original_labels):
        slots = positions_of.get(label)
        if slots:
            take_idx.append(i)
            src_idx.append(slots.pop(0))
    if not take_idx:
        return
    src = source.point_values()[:, src_idx]
    src_word = src[..., 3]
    src_missing = (src_word < 0) | (src[..., :3] == 0).all(axis=2)
    sub_missing = missing[:, take_idx]
    keep = ~sub_missing & ~src_missing
    sub_words = words[:, take_idx]
    sub_words[keep] = src_word[keep]
    sub_words[~sub_missing & src_missing] = 0.0  # filled where the source had a gap
    words[:, take_idx] = sub_words
