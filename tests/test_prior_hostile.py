"""Hostile prior caches: every corrupted or forged cache is refused with one line naming the file.

The caches are generated here from a valid one (truncated, zeroed, bit-flipped, members or manifest
keys removed, forged headers and values); ``prior info`` and ``fill --prior`` must end with exit 2 and
one ``error: <file>: ...`` line, never a traceback, and a FIFO named ``*.npz`` must not block.
"""
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from core.__main__ import main
from core.prior import build_prior, load_prior, read_manifest, save_prior
from tests.test_prior import synthetic_take

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def good_cache(tmp_path) -> Path:
    path = tmp_path / "good.npz"
    save_prior(build_prior([synthetic_take(seed=1), synthetic_take(seed=2, rate=60.0)]), path)
    return path


def _members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def _write_npz(path: Path, members: dict) -> Path:
    """An .npz with exactly these members (arrays, or raw bytes for a forged .npy)."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in members.items():
            if isinstance(value, bytes):
                archive.writestr(name + ".npy", value)
                continue
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(value), allow_pickle=True)  # a pickle payload too
            archive.writestr(name + ".npy", buffer.getvalue())
    return path


def _with_manifest(good: Path, path: Path, edit) -> Path:
    members = _members(good)
    manifest = json.loads(str(members["manifest"]))
    members["manifest"] = np.array(json.dumps(edit(manifest)))
    return _write_npz(path, members)


def _forged_header(shape) -> bytes:
    buffer = io.BytesIO()
    header = {"descr": "<f4", "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + b"\0" * 64  # far fewer bytes than the shape declares


def _drop(key):
    return lambda m: {k: v for k, v in m.items() if k != key}


def _set(key, value):
    return lambda m: {**m, key: value}


MANIFEST_EDITS = {
    "no_labels": _drop("labels"),
    "no_sources": _drop("sources"),
    "list_manifest": lambda m: [m],
    "labels_not_strings": _set("labels", [1, 2, 3]),
    "duplicate_labels": lambda m: {**m, "labels": [m["labels"][0]] * len(m["labels"])},
    "levels_absurd": _set("levels", 10 ** 9),
    "levels_negative": _set("levels", -1),
    "levels_text": _set("levels", "3"),
    "source_without_clips": lambda m: {**m, "sources": [{"path": "x.c3d"}]},
    "source_clips_outside": lambda m: {**m, "sources": [{**m["sources"][0], "clips": [0, 99]}]},
    "source_path_number": lambda m: {**m, "sources": [{**m["sources"][0], "path": 7}]},
    "version_missing": _drop("version"),
}


def _array_edits(members):
    positions, clips, rates = members["positions"], members["clips"], members["rates"]
    nan = positions.copy()
    nan[3, 2, 1] = np.nan
    return {
        "no_clips": {k: v for k, v in members.items() if k != "clips"},
        "no_positions": {k: v for k, v in members.items() if k != "positions"},
        "rates_shorter_than_clips": {**members, "rates": rates[:-1]},
        "rates_zero": {**members, "rates": np.zeros_like(rates)},
        "clips_past_the_frames": {**members, "clips": clips + 5},
        "clips_decreasing": {**members, "clips": clips[::-1].copy()},
        "positions_wrong_width": {**members, "positions": positions[:, :5]},
        "positions_absurd_shape": {**members, "positions": _forged_header((10 ** 12, 41, 3))},
        "positions_object": {**members, "positions": np.array([None, 1], dtype=object)},
        "positions_nan": {**members, "positions": nan},
        "manifest_not_string": {**members, "manifest": np.arange(3)},
        "manifest_not_json": {**members, "manifest": np.array("{not json")},
    }


def hostile_caches(good: Path, folder: Path) -> dict[str, Path]:
    data = good.read_bytes()
    out = {}

    def raw(name, blob):
        out[name] = folder / f"{name}.npz"
        out[name].write_bytes(blob)

    for cut in (0, 10, 200, len(data) // 2, len(data) - 30, len(data) - 1):
        raw(f"truncated_{cut}", data[:cut])
    raw("zeroed", bytes(len(data)))
    middle = bytearray(data)
    middle[len(data) // 3: len(data) // 3 + 512] = bytes(512)
    raw("zeroed_middle", bytes(middle))
    rng = np.random.default_rng(0)
    for i, offset in enumerate(rng.integers(0, len(data), 24)):
        flipped = bytearray(data)
        flipped[offset] ^= 1 << int(rng.integers(0, 8))
        raw(f"bitflip_{i}_{offset}", bytes(flipped))
    for name, edit in MANIFEST_EDITS.items():
        out[name] = _with_manifest(good, folder / f"{name}.npz", edit)
    for name, members in _array_edits(_members(good)).items():
        out[name] = _write_npz(folder / f"{name}.npz", members)
    return out


# Forged caches that are structurally wrong: each must be refused (a bit flip may hit bytes that do
# not matter, e.g. a zip timestamp; those must load as a valid prior or be refused, nothing else).
MUST_REFUSE = [*MANIFEST_EDITS, "no_clips", "no_positions", "rates_shorter_than_clips", "rates_zero",
               "clips_past_the_frames", "clips_decreasing", "positions_wrong_width", "positions_absurd_shape",
               "positions_object", "positions_nan", "manifest_not_string", "manifest_not_json", "zeroed",
               "truncated_0", "truncated_10", "truncated_200"]


def _assert_one_line_refusal(code, err, path):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and path.name in lines[0], err


def test_every_hostile_cache_is_refused_with_one_line(good_cache, tmp_path, capsys):
    folder = tmp_path / "hostile"
    folder.mkdir()
    caches = hostile_caches(good_cache, folder)
    loaded = []
    for name, path in caches.items():
        try:
            prior = load_prior(path)
        except ValueError as error:
            assert str(error).startswith(f"{path}: not a prior cache (") and "\n" not in str(error), name
            if (name in MANIFEST_EDITS and name != "source_clips_outside") or name in ("zeroed", "truncated_0", "truncated_10", "manifest_not_json"):
                with pytest.raises(ValueError, match="not a prior cache"):
                    read_manifest(path)  # the Blender panel's summary reads only the manifest
        else:
            assert name not in MUST_REFUSE, f"{name} was accepted"
            assert prior.n_frames == prior.clips[-1] and np.isfinite(prior.positions).all()
            loaded.append(name)
            continue
        code = main(["prior", "info", str(path)])
        _assert_one_line_refusal(code, capsys.readouterr().err, path)
    assert len(loaded) < len(caches) // 4  # nearly every corruption is caught, not silently loaded


def test_fill_with_a_hostile_prior_is_refused_before_writing(good_cache, tmp_path, capsys, c3d41_dir):
    folder = tmp_path / "hostile"
    folder.mkdir()
    caches = hostile_caches(good_cache, folder)
    out = tmp_path / "out.c3d"
    flips = [n for n in caches if n.startswith("bitflip_")][:4]
    for name in ("no_labels", "list_manifest", "rates_shorter_than_clips", "positions_absurd_shape",
                 "levels_absurd", "truncated_200", *flips):
        path = caches[name]
        code = main(["fill", str(c3d41_dir / "02_01.c3d"), "-o", str(out), "--method", "linear",
                     "--prior", str(path)])
        err = capsys.readouterr().err
        if code == 0:  # a harmless bit flip: the cache is valid
            assert name.startswith("bitflip") and load_prior(path).n_frames > 0
            out.unlink()
            continue
        _assert_one_line_refusal(code, err, path)
        assert not out.exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_fifo_named_npz_is_refused_without_blocking(tmp_path, c3d41_dir):
    fifo = tmp_path / "pipe.npz"
    os.mkfifo(fifo)
    take = str(c3d41_dir / "02_01.c3d")
    for argv in (["prior", "info", str(fifo)],
                 ["fill", take, "-o", str(tmp_path / "o.c3d"), "--method", "linear", "--prior", str(fifo)],
                 ["prior", "build", take, "-o", str(fifo)]):
        run = subprocess.run([sys.executable, "-m", "core", *argv], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
        assert run.returncode == 2 and "Traceback" not in run.stderr
        assert len(run.stderr.strip().splitlines()) == 1
    with pytest.raises(ValueError, match="pipe.npz: not a prior cache \\(not a regular file\\)"):
        load_prior(fifo)


def test_a_valid_cache_still_loads(good_cache):
    prior = load_prior(good_cache)
    assert prior.n_frames == 240 and prior.levels == 3 and prior.positions.dtype == np.float32
    assert prior.positions.flags.writeable
