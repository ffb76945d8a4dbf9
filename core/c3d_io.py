"""Read a C3D file into a ``Take`` and write a ``Take`` back, keeping everything else the file held.

``read_c3d(path) -> Take`` and ``write_c3d(take, path, *, overwrite=False, template=None) -> notes``.

Conventions (docs/design.md#data-model):
- Labels: the clean label is the part after the last ``:`` (subject prefix stripped); the file's
  label is kept in ``Take.original_labels`` and written back (an inner NUL byte included). Unlabelled
  virtual points (``*0``, ``*1``...) and empty labels are kept and flagged in ``Take.unlabelled``. A
  clean label seen again gets a visible suffix: the second ``LFHD`` becomes ``LFHD#2``, the third
  ``LFHD#3``. More than 255 points use ``POINT:LABELS2``, ``LABELS3``... (``C3DFile.point_labels``).
- Units ``mm``, ``cm``, ``m`` (any case; blank means mm) become millimetres on read and go back to
  the take's units on write (``C3DFile.point_units``).
- A sample is missing (NaN) when its residual word is negative or its x, y, z are all exactly zero.
- Generated samples (``Take.filled``, ``Take.generated``): written with residual word 0 (residual 0,
  camera mask 0: "calculated, not measured" in C3D), still-missing samples with -1; the ranges
  (marker, start, stop, method, confidence) go into the MOCAP_GAPFILL parameter group, which other
  tools ignore (``_fill_group`` gives its layout). On read the residual words decide: word 0 is
  calculated in files that also hold measured samples with a word > 0, a word > 0 is measured
  always; the group only adds method and confidence to word-0 samples (and, in files with 0
  everywhere, says which of them were filled). To mark new fills, pass
  them on the take: ``take.with_positions(result.positions, filled=take.filled + new_ranges)``
  (``core.take.filled_ranges`` turns a fill mask into ranges).
- Writing: the template (``template=`` or the take's ``source_path``) gives the header events and
  every parameter group (names, descriptions, types and dimensions kept exactly), and its analog
  samples (and other data blocks such as ROTATION) are copied unchanged; the point data are
  replaced. The parameters the writer sets: POINT:USED, FRAMES, LONG_FRAMES, SCALE, RATE,
  DATA_START, UNITS and LABELS/DESCRIPTIONS (only where they changed), TRIAL:ACTUAL_START/END_FIELD,
  other groups' DATA_START, ANALOG:USED / RATE where they do not describe the analog samples
  written, and the MOCAP_GAPFILL group. The output is always Intel float32 (integer sources are
  promoted: their int16 * scale values are exact in float32 to within float32 rounding). Observed
  samples keep the template's residual/camera word where the template observed them too, and get 0
  where the template had a gap. 65,535 frames or more: POINT:FRAMES and the header saturate at
  65,535 (ezc3d refuses the float POINT:FRAMES that c3d.org allows), POINT:LONG_FRAMES and
  TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD (32-bit, Vicon's convention) carry the true range; an
  empty ROTATION group is dropped (ezc3d reads at most 65,535 frames of a file with one).
- What is written must read back: the output is parsed in memory before any file is created. Safe
  repairs of the template (ANALOG:USED disagreeing with the samples, ANALOG:RATE NaN) are made and
  returned as one-line notes; anything else is refused with a one-line ``C3DError`` -- such as a
  template whose parameter section ends early (a record offset of 0) before its ANALOG:SCALE or
  OFFSET: other readers see those, and without them ezc3d crashes on the output.
- The destination is checked and the file written by ``core.files`` (as every file the tool
  writes): through a temporary file and ``os.replace``, never over an existing file (the input
  included) unless ``overwrite=True``, never over one that is not a regular file.
- A template with analog (or ROTATION) data and another frame count than the take is refused:
  those samples could not stay aligned. An observed sample exactly at (0, 0, 0) reads back as
  missing: that is the all-zero convention.
- Reading and writing are pure numpy, in-process (``core.c3d_format`` says why, with the measured
  figures); ezc3d is not needed at run time, only in the tests as an independent reader.
"""
from __future__ import annotations

import os
import re

import numpy as np

from . import c3d_format as fmt
from . import files
from .errors import C3DError
from .take import FilledRange, Take, filled_ranges

same_file = files.same_file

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


FILL_GROUP = "MOCAP_GAPFILL"  # this add-on's parameter group: the filled ranges (other tools ignore it)
_RANGE_FIELDS = 5  # point index, start, stop (0-based samples, stop exclusive), method index, confidence


def read_c3d(path: str | os.PathLike, *, notes: list[str] | None = None) -> Take:
    """The take of ``read_c3d_file``: the marker trajectories of a C3D file."""
    return read_c3d_file(path, notes=notes)[0]


def read_c3d_file(path: str | os.PathLike, *, notes: list[str] | None = None) -> tuple[Take, fmt.C3DFile]:
    """Read the marker trajectories of a C3D file (millimetres, NaN = missing).

    ``Take.filled`` lists the samples that were calculated, not measured. The residual words
    decide: a present sample with a word > 0 is measured, always; one with word 0 (residual 0,
    camera mask 0, the C3D convention for "interpolated") is calculated in a file that also holds
    measured words > 0 (files with 0 everywhere, as many exporters write, are all measured). The
    MOCAP_GAPFILL group, a hint written by ``write_c3d``, adds the method and confidence of its
    ranges, and in files with 0 everywhere says which word-0 samples were filled -- only ever on
    word-0 samples: a range over measured samples is cut at them, an invalid row is ignored, a
    confidence outside [0, 1] is clipped. What was ignored or clipped is appended to ``notes``
    (one line, naming the file) when a list is given. Returns the take and the parsed file, which
    ``write_c3d(template=...)`` takes as it is (a take written back is parsed once)."""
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
    problems: list[str] = []
    filled = _read_filled(c3d, labels, word, missing, problems)
    if problems and notes is not None:
        notes.append(f"{path}: {FILL_GROUP} group: " + "; ".join(problems))
    take = Take(labels=labels, positions=xyz, rate=c3d.rate, first_frame=int(c3d.first_frame), units=units,
                original_labels=original, unlabelled=unlabelled, source_path=os.path.abspath(path), filled=filled)
    return take, c3d


def _read_filled(c3d: fmt.C3DFile, labels: list[str], word: np.ndarray, missing: np.ndarray,
                 problems: list[str]) -> tuple[FilledRange, ...]:
    """The calculated samples as ranges (see ``read_c3d``): the group's ranges on word-0 samples,
    then, in files with measured words, the word-0 samples no range describes."""
    with np.errstate(invalid="ignore"):
        calculated = (word == 0) & ~missing
        measured = ~missing & ~calculated  # a word > 0 (or a NaN word): never generated
        residuals_say = bool((word > 0).any())
    described: tuple[FilledRange, ...] = ()
    if FILL_GROUP in c3d.groups:
        described = _filled_from_group(c3d.groups[FILL_GROUP], labels, measured, calculated, problems)
    if not residuals_say:
        return described
    covered = np.zeros_like(calculated)
    column = {label: k for k, label in enumerate(labels)}
    for r in described:
        covered[r.start:r.stop, column[r.marker]] = True
    return described + filled_ranges(labels, calculated & ~covered)


def _group_rows(group: fmt.Group, problems: list[str]) -> np.ndarray:
    """The (rows, 5) float matrix of RANGES, RANGES2...; a parameter of another layout ends the list."""
    rows = []
    for k in range(1, 10_000):
        name = "RANGES" if k == 1 else f"RANGES{k}"
        param = group.params.get(name)
        if param is None:
            break
        if param.type != fmt.FLOAT or len(param.dims) != 2 or param.dims[0] != _RANGE_FIELDS:
            problems.append(f"{name} is not a float ({_RANGE_FIELDS}, n) matrix: it and what follows ignored")
            break
        rows.append(param.floats().reshape(-1, _RANGE_FIELDS))
    return np.concatenate(rows) if rows else np.zeros((0, _RANGE_FIELDS))


def _filled_from_group(group: fmt.Group, labels: list[str], measured: np.ndarray, calculated: np.ndarray,
                       problems: list[str]) -> tuple[FilledRange, ...]:
    """The MOCAP_GAPFILL ranges, each judged on its own: a row that does not fit this file (another
    tool edited it) is ignored, a range is cut at measured samples and kept only where it holds
    calculated ones, a confidence outside [0, 1] is clipped; ``problems`` gets the counts."""
    param = group.params.get("METHODS")
    methods = param.strings() if param is not None and param.type == fmt.CHAR else []
    n_frames = measured.shape[0]
    out, invalid, on_measured, clipped = [], 0, 0, 0
    for row in _group_rows(group, problems):
        point, start, stop, method, confidence = (float(v) for v in row)
        if not (np.isfinite([point, start, stop, method]).all() and point == int(point) and start == int(start)
                and stop == int(stop) and 0 <= point < len(labels) and 0 <= start < stop <= n_frames):
            invalid += 1
            continue
        k, start, stop = int(point), int(start), int(stop)
        if np.isfinite(confidence) and not 0 <= confidence <= 1 or np.isinf(confidence):
            confidence, clipped = float(np.clip(confidence, 0.0, 1.0)), clipped + 1
        name = methods[int(method)] if 0 <= method < len(methods) else ""
        pieces = _runs(~measured[start:stop, k], start)
        kept = [(a, b) for a, b in pieces if calculated[a:b, k].any()]
        if measured[start:stop, k].any() or len(kept) < len(pieces) or not kept:
            on_measured += 1
        out.extend(FilledRange(labels[k], a, b, name, confidence) for a, b in kept)
    if invalid:
        problems.append(f"{invalid} range(s) that do not fit the file ignored")
    if on_measured:
        problems.append(f"{on_measured} range(s) over measured or missing samples kept only on the "
                        "calculated ones (residual 0)")
    if clipped:
        problems.append(f"{clipped} confidence(s) outside [0, 1] clipped")
    return tuple(out)


def _runs(mask: np.ndarray, offset: int) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a 1-D mask, shifted by ``offset``."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(a) + offset, int(b) + offset) for a, b in zip(edges[::2], edges[1::2])]


# ---------------------------------------------------------------------------------------------
# Writing


def _set(group: fmt.Group, param: fmt.Parameter) -> None:
    """Replace or add a parameter, keeping an existing one's name (its case), description, lock and
    dimensions (a scalar stays a scalar) when the value count is the same."""
    old = group.params.get(param.name.upper())
    if old is not None:
        param.name = old.name
        param.description = old.description or param.description
        param.locked = old.locked
        if old.type == param.type and old.count == param.count and old.type != fmt.CHAR:
            param.dims = old.dims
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
    if not (np.isfinite(take.rate) and 0 < take.rate <= 1e6):
        raise C3DError(f"{path}: invalid frame rate {take.rate}")
    if not 0 <= int(take.first_frame) < 2 ** 31:
        raise C3DError(f"{path}: first frame {take.first_frame} cannot be stored")
    if take.n_markers > 65535:
        raise C3DError(f"{path}: {take.n_markers} markers do not fit a C3D header")


def _destination(path: str, take: Take, overwrite: bool) -> str:
    try:
        return files.check_destination(path, overwrite=overwrite, source=take.source_path)
    except files.WriteError as error:
        raise C3DError(str(error)) from None


def write_c3d(take: Take, path: str | os.PathLike, *, overwrite: bool = False,
              template: str | os.PathLike | fmt.C3DFile | None = None) -> list[str]:
    """Write ``take`` to ``path`` (see the module doc for what is kept and how).

    The output is parsed back in memory before any file is created: a file this reader (or, by
    the rules it checks, ezc3d) would reject is never written -- safe repairs of the template's
    parameters are made and returned as notes (one line each, for the caller to show), anything
    else raises ``C3DError`` naming the file. Samples in ``take.filled`` get residual word 0 and
    their ranges go into the MOCAP_GAPFILL group. Returns the notes (empty when nothing needed
    repair). ``template``: a path, or a file ``read_c3d_file`` parsed (not parsed again)."""
    path = os.fspath(path)
    out = _destination(path, take, overwrite)
    _check_take(take, path)
    if isinstance(template, fmt.C3DFile):  # parsed already (``read_c3d_file``)
        template_path, source = template.path, template
    else:
        template_path = os.fspath(template) if template is not None else take.source_path
        source = None
    if source is None and template_path is not None:
        if not os.path.exists(template_path):
            raise C3DError(f"{path}: template {template_path} not found "
                           "(set take.source_path = None to write without a template)")
        source = fmt.parse(template_path)
    notes: list[str] = []
    try:
        parts = _encode(take, source, path, notes)
    except C3DError:
        raise
    except (ValueError, TypeError, OverflowError) as error:
        raise C3DError(f"{path}: cannot write ({error})") from None
    _check_output(path, parts, take, source)
    try:
        notes += files.atomic_write(out, parts)
    except files.WriteError as error:
        raise C3DError(str(error)) from None
    return [f"{path}: {note}" for note in notes]


def _check_output(path: str, parts: list, take: Take, source: fmt.C3DFile | None) -> None:
    """Parse the output bytes as a reader would; refuse (one line) anything that would not read back."""
    buffer = b"".join(parts)
    try:
        c3d = fmt.parse(path, buffer)
        units, _ = c3d.point_units()
    except C3DError as error:
        raise C3DError(f"{path}: not written: the output would not read back "
                       f"({str(error).removeprefix(path + ': ')})") from None
    got = (c3d.n_points, c3d.n_frames, c3d.first_frame, units)
    want = (take.n_markers, take.n_frames, int(take.first_frame), take.units)
    if got != want:
        raise C3DError(f"{path}: not written: the output would read back as (points, frames, first frame, "
                       f"units) {got} instead of {want}")
    # ezc3d places every frame by ANALOG:USED x ANALOG:RATE / POINT:RATE: they must match the data
    if c3d.analog_per_frame and fmt._analog_from_parameters(c3d.groups, c3d.rate, -1) != c3d.analog_per_frame:
        raise C3DError(f"{path}: not written: ANALOG:USED and ANALOG:RATE do not describe the "
                       f"{c3d.analog_per_frame} analog samples per frame")
    if c3d.analog_per_frame and source is not None and source.ended_early:
        _check_analog_group(path, c3d.groups["ANALOG"], source.path)


# What ezc3d needs of an ANALOG group with samples: SCALE and OFFSET of one value per channel (it
# indexes them per channel: without them it crashed with SIGSEGV, measured) and these types (others
# it refuses). A template whose parameter section ends early (a record offset of 0 inside ANALOG)
# lacks them here though other readers see them: the output would lose them and not read.
_ANALOG_NEEDS = {"SCALE": (fmt.FLOAT,), "OFFSET": (fmt.INT, fmt.BYTE)}
_ANALOG_TYPES = {"GEN_SCALE": (fmt.FLOAT,), "RATE": (fmt.FLOAT,), "USED": (fmt.INT, fmt.BYTE)}


def _check_analog_group(path: str, group: fmt.Group, template: str) -> None:
    channels = int(group.params["USED"].uints()[0]) if "USED" in group.params else 0
    for name, types in {**_ANALOG_NEEDS, **_ANALOG_TYPES}.items():
        param = group.params.get(name)
        if param is None and name not in _ANALOG_NEEDS:
            continue
        if param is None or param.type not in types or (name in _ANALOG_NEEDS and param.count < channels):
            raise C3DError(f"{path}: not written: the parameter section of {template} ends early (a record "
                           f"offset of 0), so its ANALOG:{name} is not read; other readers could not read "
                           "the output")


def _encode(take: Take, source: fmt.C3DFile | None, path: str, notes: list[str]) -> list:
    """Header, parameter section and data block of the output file, as byte-like parts."""
    analog_per_frame, analog_subframes, analog = _analog_samples(source, take.n_frames, path)
    values, generated = _point_block(take, source, analog_per_frame, path)
    if analog is not None:
        values[:, 4 * take.n_markers:] = analog
    scale = -abs(source.scale) if source is not None and source.scale else -0.1
    groups = _copy_groups(source.groups) if source is not None else {}
    _point_parameters(groups, take, source, scale)
    _trial_parameters(groups, take)
    _repair_analog(groups, take.rate, analog_per_frame, source is None, path, notes)
    extras = _extra_blocks(source, path, take.n_frames) if source is not None else []
    empty = groups.get("ROTATION")
    if take.n_frames > 65535 and empty is not None and "ROTATION" not in {name for name, _ in extras}:
        # ezc3d stops at 65,535 frames in any file with a ROTATION group; this one holds no data
        del groups["ROTATION"]
        notes.append("dropped the empty ROTATION group (with one, ezc3d reads at most 65,535 frames)")
    words = values[:, :4 * take.n_markers].reshape(take.n_frames, take.n_markers, 4)[..., 3]
    _fill_group(groups, take, words, generated, notes)
    section, data_start, tail = _place_blocks(groups, values.nbytes, extras)
    fields = fmt.HeaderFields(n_points=take.n_markers, analog_per_frame=analog_per_frame,
                              first_frame=int(take.first_frame), n_frames=take.n_frames, scale=scale,
                              data_start=data_start, analog_subframes=analog_subframes, rate=take.rate)
    header = fmt.build_header(source.header if source is not None else None, fields)
    data = memoryview(values.reshape(-1)).cast("B") if values.size else b""
    return [header, section, data, bytes((-values.nbytes) % fmt.BLOCK)] + tail


def _analog_samples(source: fmt.C3DFile | None, n: int, path: str):
    """(analog samples per frame, analog subframes, the samples or None) copied from the template."""
    if source is None or not source.analog_per_frame:
        return 0, 1, None
    if source.n_frames != n:
        raise C3DError(f"{path}: the take has {n} frames but its template {source.path} has "
                       f"{source.n_frames}: its analog data cannot be kept aligned")
    analog = source.analog_values()
    if not source.is_float:
        fmt_param = source.param("ANALOG", "FORMAT")
        if fmt_param is not None and fmt_param.type == fmt.CHAR and fmt_param.string().upper() == "UNSIGNED":
            analog = analog.view(np.uint16)
    subframes = int(np.frombuffer(source.header, "<u2", 1, 18)[0]) or 1
    return source.analog_per_frame, subframes, analog


def _point_block(take: Take, source: fmt.C3DFile | None, analog_per_frame: int, path: str):
    """(frames, 4 x markers + analog) float32: x, y, z in the take's units and the residual word
    (-1 missing, 0 calculated, the template's word where it measured the sample too); and the
    generated samples: ``take.generated`` and those the template has a gap at (filled without a range)."""
    n, m = take.n_frames, take.n_markers
    factor = UNIT_SCALE[take.units]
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
    generated = take.generated
    if source is not None and source.n_frames == n and source.n_points:
        generated |= _keep_residual_words(take, source, words, missing)
    words[generated] = 0.0  # residual 0 and camera mask 0: calculated, not measured
    return values, generated


def _point_parameters(groups: dict[str, fmt.Group], take: Take, source: fmt.C3DFile | None, scale: float) -> None:
    n, m = take.n_frames, take.n_markers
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


def _trial_parameters(groups: dict[str, fmt.Group], take: Take) -> None:
    first, n = int(take.first_frame), take.n_frames
    if "TRIAL" in groups or n >= 65535 or first > 65535:
        trial = _group(groups, "TRIAL")
        last = first + n - 1
        _set(trial, fmt.int_param("ACTUAL_START_FIELD", [first & 0xFFFF, first >> 16]))
        _set(trial, fmt.int_param("ACTUAL_END_FIELD", [last & 0xFFFF, last >> 16]))


def _number(param: fmt.Parameter | None, unsigned: bool = False) -> float | None:
    if param is None or param.type == fmt.CHAR or param.count < 1:
        return None
    return float((param.uints() if unsigned else param.floats())[0])


def _repair_analog(groups: dict[str, fmt.Group], rate: float, analog_per_frame: int, new_file: bool,
                   path: str, notes: list[str]) -> None:
    """Make ANALOG:USED and ANALOG:RATE describe the analog samples written (``analog_per_frame``
    per point frame), as other readers need; a note says what changed, C3DError when no repair is safe."""
    if new_file:
        group = _group(groups, "ANALOG")
        _set(group, fmt.int_param("USED", [0]))
        _set(group, fmt.float_param("RATE", [rate]))
        return
    group = groups.get("ANALOG")
    if group is None:
        if analog_per_frame:  # a bare new group would need SCALE, OFFSET... that nothing can tell
            raise C3DError(f"{path}: not written: the template has {analog_per_frame} analog samples per "
                           "frame but no ANALOG group describing them")
        return
    channels = _number(group.params.get("USED"), unsigned=True)
    arate = _number(group.params.get("RATE"))
    ratio = arate / rate if arate is not None and np.isfinite(arate) and arate > 0 else None
    whole = ratio is not None and ratio >= 0.5 and abs(ratio - round(ratio)) <= 1e-3
    if not analog_per_frame:
        if channels:
            _set(group, fmt.int_param("USED", [0]))
            notes.append(f"ANALOG:USED was {channels:g} but the data hold no analog samples: set to 0")
        if arate is not None and not (np.isfinite(arate) and arate >= 0):
            _set(group, fmt.float_param("RATE", [rate]))
            notes.append(f"ANALOG:RATE was {arate:g}: set to the point rate {rate:g} (no analog samples)")
        return
    if whole and channels and channels * round(ratio) == analog_per_frame:
        return
    if whole and analog_per_frame % round(ratio) == 0:
        used = analog_per_frame // round(ratio)
        _set(group, fmt.int_param("USED", [used]))
        notes.append(f"ANALOG:USED was {channels} but the data hold {used} channels: set to {used}")
    elif channels and analog_per_frame % int(channels) == 0:
        new_rate = rate * (analog_per_frame // int(channels))
        _set(group, fmt.float_param("RATE", [new_rate]))
        notes.append(f"ANALOG:RATE was {arate} but the data hold {analog_per_frame // int(channels)} samples "
                     f"per frame of {channels:g} channels: set to {new_rate:g}")
    else:
        raise C3DError(f"{path}: not written: the {analog_per_frame} analog samples per frame of the template "
                       f"fit neither ANALOG:USED ({channels}) nor ANALOG:RATE ({arate})")


def _fill_group(groups: dict[str, fmt.Group], take: Take, words: np.ndarray, generated: np.ndarray,
                notes: list[str]) -> None:
    """Replace the MOCAP_GAPFILL group with the ranges of the ``generated`` samples: the take's
    filled ranges (those with present samples) and, without a method, the samples filled where the
    template had a gap -- unless the residual words say the same (no method or confidence, and
    measured words > 0 in the file): then the parameters stay as they were.

    RANGES (RANGES2...: 255 ranges each) is a float (5, ranges) matrix, one column per range: point
    index (0-based, in POINT:LABELS order), start and stop (0-based samples of the data block, stop
    exclusive), method (0-based index into METHODS) and confidence (0-1, NaN unknown)."""
    groups.pop(FILL_GROUP, None)
    if not generated.any():
        return
    marked, column = take.generated, {label: k for k, label in enumerate(take.labels)}
    ranges = [r for r in take.filled if r.marker in column and marked[max(r.start, 0):r.stop, column[r.marker]].any()]
    ranges += filled_ranges(take.labels, generated & ~marked)
    if not ranges:
        return
    described = any(r.method or np.isfinite(r.confidence) for r in ranges)
    if not described and (words > 0).any() and np.array_equal(words == 0, generated):
        return  # the residuals alone say it (``read_c3d``)
    methods = sorted({r.method for r in ranges})
    rows = np.array([[column[r.marker], max(r.start, 0), min(r.stop, take.n_frames), methods.index(r.method),
                      r.confidence] for r in ranges], dtype=np.float64)
    group = _group(groups, FILL_GROUP)
    group.description = b"Mocap Gap Fill: samples calculated by a gap fill, not measured"
    group.params["METHODS"] = fmt.char_param("METHODS", methods, "fill methods named by RANGES")
    group.params["METHODS"].dims = (group.params["METHODS"].dims[0], len(methods))
    for k in range(0, len(rows), fmt.MAX_LABELS_PER_PARAM):
        name = "RANGES" if k == 0 else f"RANGES{k // fmt.MAX_LABELS_PER_PARAM + 1}"
        chunk = rows[k:k + fmt.MAX_LABELS_PER_PARAM]
        group.params[name] = fmt.Parameter(name, fmt.FLOAT, (_RANGE_FIELDS, len(chunk)), chunk.astype("<f4").tobytes(),
                                           b"point, start, stop (0-based, exclusive), method, confidence")
    try:
        fmt.serialize_parameters(groups)
    except ValueError:  # the parameter section has 255 blocks at most
        del groups[FILL_GROUP]
        notes.append(f"{len(ranges)} filled ranges do not fit the parameter section: "
                     "the filled samples are marked by residual 0 only")


def _place_blocks(groups: dict[str, fmt.Group], point_bytes: int, extras: list[tuple[str, bytes]]):
    """(parameter section, POINT:DATA_START block, the other data blocks with their padding): the
    section's size sets the pointers, which are in the section, so it is serialised twice."""
    point = groups["POINT"]
    _set(point, fmt.int_param("DATA_START", [0]))
    for group, _ in extras:
        _set(groups[group], fmt.int_param("DATA_START", [0]))
    data_start = 2 + len(fmt.serialize_parameters(groups)) // fmt.BLOCK
    _set(point, fmt.int_param("DATA_START", [data_start]))
    block = data_start + -(-point_bytes // fmt.BLOCK)
    tail: list = []
    for group, segment in extras:  # other data blocks (e.g. ROTATION) follow the point data
        _set(groups[group], fmt.int_param("DATA_START", [block]))  # past 65,535 it wraps, as ezc3d writes
        tail += [segment, bytes((-len(segment)) % fmt.BLOCK)]
        block += -(-len(segment) // fmt.BLOCK)
    kept = {name for name, _ in extras} | {"POINT"}
    for name, group in groups.items():  # an empty group's pointer (ezc3d's ROTATION): past the data
        old = group.params.get("DATA_START")
        if name not in kept and old is not None and old.type == fmt.INT and old.count == 1:
            _set(group, fmt.int_param("DATA_START", [block]))
    return fmt.serialize_parameters(groups), data_start, tail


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


def _keep_residual_words(take: Take, source: fmt.C3DFile, words: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Carry the template's residual/camera words over for samples both files observe; returns the
    samples the take has where the template (matched by label) had a gap: filled."""
    filled = np.zeros(missing.shape, dtype=bool)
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
        return filled
    src = source.point_values()[:, src_idx]
    src_word = src[..., 3]
    src_missing = (src_word < 0) | (src[..., :3] == 0).all(axis=2)
    sub_missing = missing[:, take_idx]
    keep = ~sub_missing & ~src_missing
    sub_words = words[:, take_idx]
    sub_words[keep] = src_word[keep]
    words[:, take_idx] = sub_words
    filled[:, take_idx] = ~sub_missing & src_missing
    return filled
