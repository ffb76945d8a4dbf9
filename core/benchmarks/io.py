"""C3D read/write speed on a 10-minute take (72,000 frames, 41 markers, 120 Hz, tiled from a real one).

Prints medians of several runs for read_c3d and write_c3d (targets: read <= 1 s, write <= 1 s),
read_c3d on every long-take layout of ``long_take_layouts`` (other tools' ways of storing more than
65,535 frames), and, for comparison, bare ezc3d 1.7.2 reading the same file (unless --no-ezc3d).
The layout builder is also used by tests/test_c3d_long_layouts.py.
"""
from __future__ import annotations

import os
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import median_time

ROOT = Path(__file__).resolve().parents[2]


def add_arguments(parser) -> None:
    parser.add_argument("--source", default=str(ROOT.parent / "shared" / "data" / "c3d41" / "135_02.c3d"),
                        help="a real 41-marker take to tile")
    parser.add_argument("--frames", type=int, default=72_000, help="frames of the tiled take")
    parser.add_argument("--runs", type=int, default=5, help="runs per timing (median)")
    parser.add_argument("--no-ezc3d", action="store_true", help="skip the ezc3d comparison")


def tiled_take(source: str, frames: int, gaps: bool = True):
    """A real take tiled to ``frames`` frames; with ``gaps``, a few gaps, one across frame 65,535."""
    from ..c3d_io import read_c3d

    take = read_c3d(source)
    reps = -(-frames // take.n_frames)
    positions = np.tile(take.positions, (reps, 1, 1))[:frames]
    if gaps and take.n_markers > 7 and frames > 65_600:
        positions[65_500:65_600, 3] = np.nan
        positions[frames - 10:, 7] = np.nan
        positions[:5, 0] = np.nan
    return take.with_positions(positions)


def _rewrite_parameters(path: str, out: str, edit, tail: bytes = b"") -> None:
    """Copy a C3D file with edited parameters (``edit(groups)``), the data block unchanged, + ``tail``."""
    from .. import c3d_format as fmt

    c3d = fmt.parse(path)
    groups = c3d.groups
    edit(groups)
    for _ in range(2):  # the section's size sets POINT:DATA_START, which is in the section
        section = fmt.serialize_parameters(groups)
        start = 2 + len(section) // fmt.BLOCK
        groups["POINT"].params["DATA_START"] = fmt.int_param("DATA_START", [start])
    header = bytearray(c3d.header)
    header[16:18] = struct.pack("<H", start)
    data = c3d.buffer[c3d.data_offset:]
    with open(out, "wb") as stream:
        stream.write(bytes(header) + fmt.serialize_parameters(groups) + data + tail)


def _without(*names):
    def edit(groups):
        for name in names:
            group, _, param = name.partition(":")
            if param:
                groups[group].params.pop(param, None)
            else:
                groups.pop(group, None)
    return edit


def _with_rotation(n_frames: int, data_blocks_end: int):
    """A ROTATION group holding one 4x4 rotation (+ reliability) per frame after the point data, its
    16-bit DATA_START wrapped as a long file forces; returns (edit, tail bytes)."""
    from .. import c3d_format as fmt

    rotation = np.zeros((n_frames, 17), "<f4")
    rotation[:, [0, 5, 10, 15]] = 1.0  # identity matrices, reliability 0
    tail = rotation.tobytes() + bytes((-rotation.nbytes) % fmt.BLOCK)

    def edit(groups):
        _without("TRIAL", "POINT:LONG_FRAMES")(groups)
        used = {g.id for g in groups.values()}
        group = fmt.Group(next(i for i in range(1, 128) if i not in used), "ROTATION")
        group.params["USED"] = fmt.int_param("USED", [1], scalar=True)
        group.params["RATIO"] = fmt.int_param("RATIO", [1], scalar=True)
        group.params["RATE"] = fmt.float_param("RATE", [120.0], scalar=True)
        group.params["LABELS"] = fmt.char_param("LABELS", ["pelvis_4X4"])
        group.params["DATA_START"] = fmt.int_param("DATA_START", [data_blocks_end], scalar=True)  # & 0xFFFF
        groups["ROTATION"] = group
    return edit, tail


def _ezc3d_write(take, path: str, trial: bool) -> None:
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(take.rate)]
    c["parameters"]["POINT"]["UNITS"]["value"] = [take.units]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(take.original_labels)
    points = np.ones((4, take.n_markers, take.n_frames))
    points[:3] = np.moveaxis(take.positions, (0, 1, 2), (2, 1, 0))
    c["data"]["points"] = points
    if trial:  # as Vicon does for long takes (ezc3d's Python API stores them as floats)
        first, last = take.first_frame, take.first_frame + take.n_frames - 1
        c.add_parameter("TRIAL", "ACTUAL_START_FIELD", [first & 0xFFFF, first >> 16])
        c.add_parameter("TRIAL", "ACTUAL_END_FIELD", [last & 0xFFFF, last >> 16])
    c.write(path)


def long_take_layouts(take, folder: str, ezc3d: bool = True) -> dict[str, str]:
    """The long-take layouts met in real files, each written to ``folder``: name -> path.

    ours: this project's writer (POINT:LONG_FRAMES and TRIAL); long_frames_only / data_size_only:
    the same with TRIAL (and LONG_FRAMES) removed, the count implied by the data block size;
    rotation_wrapped: data_size_only plus a ROTATION data block whose 16-bit DATA_START wrapped;
    ezc3d_trial / ezc3d_plain: ezc3d 1.7.2 with / without TRIAL:ACTUAL_START/END_FIELD (its empty
    ROTATION group's DATA_START wraps into the point data)."""
    from .. import c3d_format as fmt
    from ..c3d_io import write_c3d

    paths = {name: os.path.join(folder, f"{name}.c3d") for name in
             ("ours", "long_frames_only", "data_size_only", "rotation_wrapped")}
    write_c3d(take, paths["ours"], overwrite=True)
    _rewrite_parameters(paths["ours"], paths["long_frames_only"], _without("TRIAL"))
    _rewrite_parameters(paths["ours"], paths["data_size_only"], _without("TRIAL", "POINT:LONG_FRAMES"))
    edit, tail = _with_rotation(take.n_frames, 1)  # first pass: where the point data end
    _rewrite_parameters(paths["ours"], paths["rotation_wrapped"], edit, tail)
    end_block = (os.path.getsize(paths["rotation_wrapped"]) - len(tail)) // fmt.BLOCK + 1
    edit, tail = _with_rotation(take.n_frames, end_block)
    _rewrite_parameters(paths["ours"], paths["rotation_wrapped"], edit, tail)
    if ezc3d:
        for name, trial in (("ezc3d_trial", True), ("ezc3d_plain", False)):
            paths[name] = os.path.join(folder, f"{name}.c3d")
            _ezc3d_write(take, paths[name], trial)
    return paths


def _time_layouts(take, tmp: str, runs: int, with_ezc3d: bool) -> None:
    from ..c3d_io import read_c3d

    for name, path in long_take_layouts(take, tmp, ezc3d=with_ezc3d).items():
        median, _ = median_time(lambda: read_c3d(path), runs)
        back = read_c3d(path)
        same = np.array_equal(back.positions, take.positions, equal_nan=True)
        print(f"  read_c3d {name:<17} median {median:.3f} s of {runs} runs  {back.n_frames} frames, "
              f"positions {'equal to' if same else 'DIFFERENT from'} those written")


def run(args) -> int:
    from ..c3d_io import read_c3d, write_c3d

    if not os.path.isfile(args.source):
        print(f"source take not found: {args.source} (pass --source)", file=sys.stderr)
        return 1
    long_take = tiled_take(args.source, args.frames, gaps=False)
    print(f"take: {long_take.n_frames} frames x {long_take.n_markers} markers at {long_take.rate:g} Hz "
          f"({long_take.duration / 60:.1f} min), tiled from {os.path.basename(args.source)}; "
          f"{long_take.missing.mean() * 100:.2f} % missing")
    try:
        import ezc3d
    except ImportError:
        ezc3d = None
    with_ezc3d = ezc3d is not None and not args.no_ezc3d
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "long.c3d")
        write_c3d(long_take, path)  # warm-up (page cache, imports)
        size = os.path.getsize(path)
        read_c3d(path)
        write_median, write_times = median_time(lambda: write_c3d(long_take, path, overwrite=True), args.runs)
        read_median, read_times = median_time(lambda: read_c3d(path), args.runs)
        back = read_c3d(path)
        assert back.n_frames == long_take.n_frames
        load = f"machine load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "machine"
        print(f"file: {size / 1e6:.1f} MB; {load} on {os.cpu_count()} cores (timings are wall clock)")
        print(f"read_c3d   median {read_median:.3f} s of {args.runs} runs  (target <= 1 s)  "
              f"[{', '.join(f'{t:.3f}' for t in read_times)}]")
        print(f"write_c3d  median {write_median:.3f} s of {args.runs} runs  (target <= 1 s)  "
              f"[{', '.join(f'{t:.3f}' for t in write_times)}]")
        print("long-take layouts (written by this project and by other tools):")
        _time_layouts(long_take, tmp, args.runs, with_ezc3d)
        if with_ezc3d:
            ez_median, _ = median_time(lambda: ezc3d.c3d(path), min(args.runs, 3))
            c = ezc3d.c3d(path)
            frames = c["data"]["points"].shape[2]
            print(f"ezc3d read  median {ez_median:.3f} s of {min(args.runs, 3)} runs (for comparison; "
                  f"{frames} frames)")
            out = os.path.join(tmp, "ezc3d.c3d")
            ez_write, _ = median_time(lambda: c.write(out), min(args.runs, 3))
            print(f"ezc3d write median {ez_write:.3f} s of {min(args.runs, 3)} runs (for comparison)")
    return 0
