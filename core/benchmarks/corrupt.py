"""Corrupted C3D files: how read_c3d and bare ezc3d fare (loaded / refused / crashed / hung).

Builds a corpus from real files (truncations at many offsets, byte flips in the first three blocks,
hostile parameters, parameter sections that end early inside the ANALOG group, random bytes, an
empty file, a directory, a missing path), reads each one in a
child process with a time limit and prints the counts. Then writes every file this reader loads back
out with write_c3d and re-reads each output with read_c3d and with bare ezc3d (child processes: ezc3d
can crash), printing how many fail and how many crashed (target 0). The corpus builder is also used by
tests/test_c3d_corrupt.py.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SOURCES = ("c3d41/02_01.c3d", "formats/c3d_org/Sample01/Eb015pi.c3d", "formats/c3d_org/Sample02/dec_real.c3d")
# Sources of the damaged layouts only (``zero_offset_files``): analog samples, and an ANALOG group
# whose SCALE and OFFSET come after USED and RATE, so a section ending early keeps a readable file.
DAMAGED_SOURCES = ("other_sets/opensim_tests_33/sideCutting.c3d",)

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # core/ in a checkout, mocap_gapfill/ when installed
OURS = (
    "import sys, types\n"
    "core = types.ModuleType('core')  # the package without its __init__ (which imports scipy): a lean child\n"
    "core.__path__ = [sys.argv[2]]\n"
    "sys.modules['core'] = core\n"
    "from core.c3d_io import read_c3d\n"
    "from core.errors import C3DError\n"
    "try:\n"
    "    t = read_c3d(sys.argv[1])\n"
    "except C3DError as e:\n"
    "    print('REFUSED', e)\n"
    "else:\n"
    "    print('LOADED', t.n_frames, t.n_markers)\n"
)
BARE_EZC3D = (
    "import sys, ezc3d\n"
    "try:\n"
    "    c = ezc3d.c3d(sys.argv[1])\n"
    "except Exception as e:\n"
    "    print('REFUSED', type(e).__name__, str(e).splitlines()[0] if str(e) else '')\n"
    "else:\n"
    "    print('LOADED', c['data']['points'].shape)\n"
)


def make_corpus(sources: list[Path], folder: Path, seed: int = 0, flips: int = 12,
                damaged: list[Path] = ()) -> list[Path]:
    """Write corrupted copies of ``sources`` into ``folder``; return their paths plus the odd cases
    (empty file, a directory, a path that does not exist) and the damaged layouts of ``damaged``
    (``zero_offset_files``)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    for source in damaged:
        out.extend(zero_offset_files(source, folder))

    def emit(name: str, data: bytes) -> None:
        path = folder / name
        path.write_bytes(data)
        out.append(path)

    for source in sources:
        data = source.read_bytes()
        stem = source.stem
        size = len(data)
        param_start = (data[0] - 1) * 512
        data_start = (int.from_bytes(data[16:18], "little") - 1) * 512
        cuts = {0, 1, 2, 100, 511, 512, 513, 516, 600, 1024, param_start + 10, data_start - 1, data_start,
                data_start + 7, data_start + 1000, size // 2, size - 512, size - 1}
        for cut in sorted(c for c in cuts if 0 <= c < size):
            emit(f"{stem}_cut{cut}.c3d", data[:cut])
        # targeted flips: parameter pointer, key, processor byte, counts, frame range, data start,
        # and the first parameter records' name length / group id / next-record offset
        targets = [0, 1, param_start + 3, 2, 3, 4, 5, 6, 8, 16, param_start + 4, param_start + 5,
                   param_start + 4 + 2 + data[param_start + 4] % 128]
        for k, at in enumerate(targets):
            blob = bytearray(data)
            blob[at] ^= 0xFF if k % 2 == 0 else 0x80
            emit(f"{stem}_hit{at}.c3d", bytes(blob))
        for k in range(flips):
            blob = bytearray(data)
            for at in rng.integers(0, min(size, 3 * 512), size=int(rng.integers(1, 5))):
                blob[at] = int(rng.integers(0, 256))
            emit(f"{stem}_flip{k}.c3d", bytes(blob))
        if data[param_start + 3] == 84:
            out.extend(hostile_parameter_files(source, folder))
    for k, n in enumerate((1000, 10_000, 100_000)):
        emit(f"random{k}.c3d", rng.integers(0, 256, n, dtype=np.uint8).tobytes())
    for k in range(3):  # random bytes behind a plausible header start: gets further into a parser
        body = rng.integers(0, 256, 20_000, dtype=np.uint8)
        body[0], body[1], body[512 + 3] = 2, 0x50, 84
        emit(f"random_header{k}.c3d", body.tobytes())
    emit("empty.c3d", b"")
    directory = folder / "a_directory.c3d"
    directory.mkdir(exist_ok=True)
    out.append(directory)
    out.append(folder / "does_not_exist.c3d")
    return out


def _records(data: bytes) -> list[tuple[int, str, int]]:
    """(group id, name, byte offset of the next-record word) of each parameter record of an Intel file."""
    pos, found = (data[0] - 1) * 512 + 4, []
    while pos + 4 <= len(data):
        n_chars, group_id = (int(b) - 256 if b > 127 else int(b) for b in data[pos:pos + 2])  # signed bytes
        if n_chars == 0 or group_id == 0:
            break
        at = pos + 2 + abs(n_chars)
        found.append((group_id, data[pos + 2:at].decode("latin-1"), at))
        step = int.from_bytes(data[at:at + 2], "little", signed=True)
        if step <= 0:
            break
        pos = at + step
    return found


def zero_offset_files(source: Path, folder: Path) -> list[Path]:
    """Copies of an Intel C3D file whose parameter section ends early: the next-record offset of one
    ANALOG parameter set to 0 (the end marker), once per ANALOG parameter. This reader keeps what
    comes before; ezc3d reads the whole section. Named ``<stem>_zero<byte>.c3d``."""
    data = source.read_bytes()
    records = _records(data)
    analog = next((-gid for gid, name, _ in records if gid < 0 and name.upper() == "ANALOG"), None)
    out = []
    for gid, _, at in records:
        if gid == analog:
            blob = bytearray(data)
            blob[at:at + 2] = bytes(2)
            path = folder / f"{source.stem}_zero{at}.c3d"
            path.write_bytes(bytes(blob))
            out.append(path)
    return out


def _set_param(group: str, param):
    def edit(groups):
        groups[group].params[param.name] = param
    return edit


HOSTILE_PARAMETERS = {  # name -> (edit of the parameter groups, header scale zeroed)
    "scale0": (lambda fmt: _set_param("POINT", fmt.float_param("SCALE", [0.0])), True),
    "scalenan": (lambda fmt: _set_param("POINT", fmt.float_param("SCALE", [float("nan")])), True),
    "analog_used9": (lambda fmt: _set_param("ANALOG", fmt.int_param("USED", [9])), False),
    "analog_ratenan": (lambda fmt: _set_param("ANALOG", fmt.float_param("RATE", [float("nan")])), False),
}


def hostile_parameter_files(source: Path, folder: Path) -> list[Path]:
    """Copies of an Intel C3D file with one hostile parameter each (``HOSTILE_PARAMETERS``):
    POINT:SCALE 0 or NaN with a zero header scale, ANALOG:USED disagreeing with the header,
    ANALOG:RATE NaN. Named ``<stem>_<kind>.c3d``."""
    from .. import c3d_format as fmt
    from .io import _rewrite_parameters

    out = []
    for kind, (make_edit, zero_scale) in HOSTILE_PARAMETERS.items():
        path = folder / f"{source.stem}_{kind}.c3d"
        try:
            _rewrite_parameters(str(source), str(path), make_edit(fmt))
        except (KeyError, fmt.C3DError):
            continue  # a group the source lacks (no ANALOG group)
        if zero_scale:
            blob = bytearray(path.read_bytes())
            blob[12:16] = bytes(4)
            path.write_bytes(bytes(blob))
        out.append(path)
    return out


def classify(path: Path, script: str, timeout: float) -> tuple[str, str, float]:
    """Read ``path`` in a child process: ('loaded'|'refused'|'crashed'|'hung'|'error', detail, seconds)."""
    start = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-c", script, str(path), str(PACKAGE_DIR)], capture_output=True,
                              text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "hung", f"no answer after {timeout:g} s", time.perf_counter() - start
    seconds = time.perf_counter() - start
    if done.returncode < 0:
        return "crashed", f"signal {-done.returncode}", seconds
    first = done.stdout.strip().splitlines()[0] if done.stdout.strip() else ""
    if done.returncode == 0 and first.startswith("LOADED"):
        return "loaded", first, seconds
    if done.returncode == 0 and first.startswith("REFUSED"):
        return "refused", first[8:], seconds
    return "error", (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1], seconds


def run_corpus(paths: list[Path], script: str, timeout: float, workers: int = 2):
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(lambda p: classify(p, script, timeout), paths))


def write_outputs(paths: list[Path], folder: Path) -> tuple[list[Path], list[str], list[str]]:
    """``write_c3d(read_c3d(p))`` for every corpus file this reader loads, in-process (this code
    raises only C3DError): (outputs written, one-line refusals to write, unexpected errors)."""
    from ..c3d_io import read_c3d, write_c3d
    from ..errors import C3DError

    folder.mkdir(parents=True, exist_ok=True)
    written, refused, errors = [], [], []
    for path in paths:
        try:
            take = read_c3d(path)
        except C3DError:
            continue
        out = folder / f"out_{path.name}"
        try:
            write_c3d(take, out, overwrite=True)
        except C3DError as error:
            refused.append(str(error))
            continue
        except Exception as error:  # noqa: BLE001 -- counted and printed: a bug to fix
            errors.append(f"{path.name}: {type(error).__name__}: {error}")
            continue
        written.append(out)
    return written, refused, errors


def _reread_outputs(paths: list[Path], tmp: Path, timeout: float, with_ezc3d: bool) -> None:
    written, refused, errors = write_outputs(paths, tmp / "outputs")
    print(f"outputs: {len(written)} written from the loaded files, {len(refused)} refused before writing "
          f"(one line each), {len(errors)} other errors")
    for line in errors:
        print(f"  write error: {line}")
    for name, script in (("read_c3d", OURS), ("bare ezc3d", BARE_EZC3D))[:2 if with_ezc3d else 1]:
        results = run_corpus(written, script, timeout)
        failed = [(p, r) for p, r in zip(written, results) if r[0] != "loaded"]
        crashed = sum(r[0] == "crashed" for _, r in failed)
        print(f"outputs re-read by {name:<10}: {len(failed)} of {len(written)} fail, {crashed} crashed (target 0)")
        for path, (kind, detail, _) in failed[:10]:
            print(f"  {name} {kind}: {path.name}: {detail}")


def add_arguments(parser) -> None:
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data"), help="the shared data folder")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds before a read counts as hung")
    parser.add_argument("--no-ezc3d", action="store_true", help="skip the bare ezc3d comparison")


def _summary(name: str, results) -> None:
    counts = {k: sum(r[0] == k for r in results) for k in ("loaded", "refused", "crashed", "hung", "error")}
    times = sorted(r[2] for r in results)
    print(f"{name:<12} tried {len(results):>4}  " + "  ".join(f"{k} {v:>3}" for k, v in counts.items())
          + f"  median {np.median(times):.2f} s, max {times[-1]:.2f} s per file (child process)")


def run(args) -> int:
    data = Path(args.data)
    sources = [data / s for s in DEFAULT_SOURCES if (data / s).is_file()]
    damaged = [data / s for s in DAMAGED_SOURCES if (data / s).is_file()]
    if not sources:
        print(f"no source files under {data}: pass --data", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        paths = make_corpus(sources, Path(tmp), damaged=damaged)
        ours = run_corpus(paths, OURS, args.timeout)
        _summary("read_c3d", ours)
        for path, (kind, detail, _) in zip(paths, ours):
            if kind not in ("loaded", "refused"):
                print(f"  read_c3d {kind}: {path.name}: {detail}")
        if not args.no_ezc3d:
            bare = run_corpus(paths, BARE_EZC3D, args.timeout)
            _summary("bare ezc3d", bare)
            for path, (kind, detail, _) in zip(paths, bare):
                if kind in ("crashed", "hung"):
                    print(f"  ezc3d {kind}: {path.name}: {detail}")
        _reread_outputs(paths, Path(tmp), args.timeout, not args.no_ezc3d)
    return 0
