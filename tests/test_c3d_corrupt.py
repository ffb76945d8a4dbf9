"""Malformed C3D files end in a one-line C3DError naming the file: never a crash, hang or traceback."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import pytest

from conftest import DATA, data_dir
from core import C3DError, read_c3d
from core.benchmarks.corrupt import (BARE_EZC3D, DAMAGED_SOURCES, DEFAULT_SOURCES, OURS, classify, make_corpus,
                                    run_corpus, write_outputs, zero_offset_files)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    data_dir("c3d41")
    sources = [DATA / s for s in DEFAULT_SOURCES[:2]]
    return make_corpus(sources, tmp_path_factory.mktemp("corrupt"), seed=2, flips=4)


@pytest.mark.slow
def test_each_corrupt_file_in_a_child_process_ends_cleanly(corpus):
    """Every read runs in its own child process: it must exit normally (no signal), within the time
    limit, with either a loaded take or a clean C3DError (no other exception, no traceback)."""
    # the copies of the first source and the odd cases (the second source is read in-process below)
    files = [p for p in corpus if not p.name.startswith(DATA.joinpath(DEFAULT_SOURCES[1]).stem)]
    results = run_corpus(files, OURS, timeout=20.0)
    bad = [(p.name, kind, detail) for p, (kind, detail, _) in zip(files, results) if kind not in ("loaded", "refused")]
    assert not bad
    refused = [(p, detail) for p, (kind, detail, _) in zip(files, results) if kind == "refused"]
    assert len(refused) > len(files) // 2  # most of these files are broken, and are said to be
    for path, detail in refused:
        assert detail.startswith(str(path)) and "\n" not in detail


def test_corrupt_files_in_process_are_fast_and_one_line(corpus):
    for path in corpus:
        start = time.perf_counter()
        try:
            take = read_c3d(path)
        except C3DError as error:
            message = str(error)
            assert message.startswith(f"{path}: ") and "\n" not in message and len(message) < 300
        else:
            assert take.positions.ndim == 3  # a flip in a description or a data value still loads
        assert time.perf_counter() - start < 3.0, path.name


@pytest.mark.parametrize("name,problem", [
    ("empty.c3d", "empty file"), ("a_directory.c3d", "directory"), ("does_not_exist.c3d", "no such file"),
    ("02_01_cut100.c3d", "too small"), ("02_01_cut1024.c3d", "parameter"), ("02_01_hit1.c3d", "not a C3D file"),
    ("02_01_cut7144.c3d", "truncated"), ("random0.c3d", "C3D"),
])
def test_messages_say_what_is_wrong(corpus, name, problem):
    path = next(p for p in corpus if p.name == name)
    with pytest.raises(C3DError, match=problem):
        read_c3d(path)


def test_truncated_data_is_refused_not_shortened(corpus):
    """A file cut inside its data block is refused: the frame count it claims is not there."""
    for path in corpus:
        if "_cut" in path.name and path.name.startswith("02_01"):
            cut = int(path.name.split("cut")[1].split(".")[0])
            if cut >= 6144:  # inside the data block of 02_01.c3d
                with pytest.raises(C3DError, match="truncated"):
                    read_c3d(path)


def test_child_classifier_sees_signals(tmp_path):
    """The harness itself tells a crash from a refusal (so the test above can fail)."""
    crash = "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)"
    assert classify(tmp_path / "x", crash, timeout=20.0)[0] == "crashed"
    assert classify(tmp_path / "x", "import time; time.sleep(5)", timeout=0.5)[0] == "hung"
    assert classify(tmp_path / "x", "raise ValueError('boom')", timeout=20.0)[0] == "error"


@pytest.mark.parametrize("name", ["02_01_hit2.c3d", "02_01_hit3.c3d", "02_01_hit4.c3d", "02_01_hit5.c3d"])
def test_corrupt_header_counts_recovered_from_parameters(corpus, name):
    """A flipped point or analog count in the header: the parameters' layout is the one the data block
    fits, so the file reads exactly as the original."""
    path = next(p for p in corpus if p.name == name)
    original = read_c3d(DATA / DEFAULT_SOURCES[0])
    take = read_c3d(path)
    assert take.labels == original.labels
    np.testing.assert_array_equal(take.positions, original.positions)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_random_mutations_in_process(tmp_path):
    """800 seeded mutations (1-5 random bytes in the header/parameter blocks, some truncated): each
    either loads or raises C3DError; no other exception, no numpy warning."""
    sources = [DATA / s for s in DEFAULT_SOURCES] + [data_dir("formats") / "btk" / "FunctionalWalk.c3d"]
    blobs = [p.read_bytes() for p in sources]
    target = tmp_path / "m.c3d"
    outcomes = {"loaded": 0, "refused": 0}
    for seed in range(800):
        rng = np.random.default_rng(seed)
        data = bytearray(blobs[seed % len(blobs)])
        param_start = (data[0] - 1) * 512
        span = min(len(data), param_start + data[param_start + 2] * 512 + 512)
        for at in rng.integers(0, span, size=rng.integers(1, 6)):
            data[at] = int(rng.integers(0, 256))
        if rng.random() < 0.2:
            data = data[:rng.integers(0, len(data))]
        target.write_bytes(bytes(data))
        try:
            read_c3d(target)
            outcomes["loaded"] += 1
        except C3DError as error:
            assert "\n" not in str(error) and "malformed C3D file (" not in str(error), str(error)
            outcomes["refused"] += 1
    assert outcomes["refused"] > 100 and outcomes["loaded"] > 100


@pytest.mark.skipif(not __import__("os").path.exists("/dev/zero"), reason="needs /dev/zero")
def test_devices_and_pipes_are_refused_not_read(tmp_path):
    """/dev/zero never ends and a FIFO blocks on open: both refused before reading."""
    import os

    with pytest.raises(C3DError, match="not a regular file"):
        read_c3d("/dev/zero")
    fifo = tmp_path / "pipe.c3d"
    os.mkfifo(fifo)
    with pytest.raises(C3DError, match="not a regular file"):
        read_c3d(fifo)


@pytest.mark.parametrize("source", DEFAULT_SOURCES[:2])
@pytest.mark.parametrize("kind", ["scale0", "scalenan"])
def test_zero_or_nan_point_scale_is_refused_in_one_line(corpus, source, kind):
    """POINT:SCALE 0 or NaN with a zero header scale: the storage of the points is unknown. Was an
    UnboundLocalError (n_points read before it was set)."""
    path = next(p for p in corpus if p.name == f"{Path(source).stem}_{kind}.c3d")
    with pytest.raises(C3DError, match=r"invalid POINT:SCALE \((0|nan), header scale 0\) for \d+ points"):
        read_c3d(path)


@pytest.mark.slow
def test_every_output_written_from_the_corpus_reads_back(corpus, tmp_path):
    """Whatever this reader loads, write_c3d writes a file this reader and ezc3d read (checked in
    child processes) or refuses in one line before writing."""
    pytest.importorskip("ezc3d")
    written, refused, errors = write_outputs(corpus, tmp_path)
    assert not errors and written
    assert all("\n" not in line and ": " in line for line in refused)
    for script in (OURS, BARE_EZC3D):
        results = run_corpus(written, script, timeout=30.0)
        failed = [(p.name, r[:2]) for p, r in zip(written, results) if r[0] != "loaded"]
        assert not failed


def test_outputs_of_a_parameter_section_ending_inside_analog_read_in_ezc3d(tmp_path):
    """A record offset of 0 inside the ANALOG group: this reader stops there, ezc3d reads on. The
    writer must not emit an ANALOG group without SCALE / OFFSET (ezc3d crashes on it): every output
    is read by ezc3d in a child process (a SIGSEGV fails this test, not pytest), or the write is
    refused in one line."""
    pytest.importorskip("ezc3d")
    folder, name = DAMAGED_SOURCES[0].rsplit("/", 1)
    damaged = zero_offset_files(data_dir(folder) / name, tmp_path)
    loaded = [p for p in damaged if run_corpus([p], BARE_EZC3D, timeout=30.0)[0][0] == "loaded"]
    assert len(loaded) >= 5  # ezc3d reads these inputs
    written, refused, errors = write_outputs(damaged, tmp_path / "out")
    assert not errors and written
    results = run_corpus(written, BARE_EZC3D, timeout=30.0)
    assert [(p.name, r[:2]) for p, r in zip(written, results) if r[0] != "loaded"] == []
    assert refused and all("\n" not in line and "ANALOG" in line for line in refused)
