"""What write_c3d writes must read back, and how a write ends: file modes, temporary files,
parameter fidelity, repaired or refused templates (issues 12 and 15)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA, ROOT, data_dir, data_files
from core import C3DError, Take, read_c3d, write_c3d
from core import c3d_format as fmt
from core import c3d_io
from core.benchmarks.corrupt import hostile_parameter_files

FORMATS = data_files("formats")
# parameters the writer sets by design (values, or added when the template lacks them)
WRITER_SET = {("POINT", "DATA_START"), ("POINT", "SCALE"), ("POINT", "FRAMES"), ("POINT", "USED"),
              ("POINT", "RATE"), ("POINT", "UNITS"), ("POINT", "LONG_FRAMES"), ("TRIAL", "ACTUAL_START_FIELD"),
              ("TRIAL", "ACTUAL_END_FIELD"), ("ANALOG", "RATE"), ("ROTATION", "DATA_START")}
EZC3D_READ = "import ezc3d, sys; c = ezc3d.c3d(sys.argv[1]); print(c['data']['points'].shape[2])"


def _take(frames=50, markers=3, seed=0, labels=None):
    rng = np.random.default_rng(seed)
    return Take(labels or [f"M{k}" for k in range(markers)], rng.uniform(10, 900, (frames, markers, 3)), rate=100.0)


def _ezc3d_frames(path) -> int:
    pytest.importorskip("ezc3d")
    done = subprocess.run([sys.executable, "-c", EZC3D_READ, str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1:] or f"signal {-done.returncode}"
    return int(done.stdout.strip())


# --- file modes -----------------------------------------------------------------------------------

@pytest.mark.skipif(os.name == "nt", reason="POSIX modes")
@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_get_the_mode_the_umask_gives(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_c3d(_take(), tmp_path / "new.c3d")
    finally:
        os.umask(old)
    assert (tmp_path / "new.c3d").stat().st_mode & 0o777 == mode


@pytest.mark.skipif(os.name == "nt", reason="POSIX modes")
def test_a_replaced_file_keeps_its_mode(tmp_path):
    out = tmp_path / "kept.c3d"
    write_c3d(_take(), out)
    os.chmod(out, 0o640)
    write_c3d(_take(seed=1), out, overwrite=True)
    assert out.stat().st_mode & 0o777 == 0o640


def test_a_device_is_never_replaced(tmp_path):
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    with pytest.raises(C3DError, match="not a regular file"):
        write_c3d(_take(), "/dev/null", overwrite=True)


# --- labels ---------------------------------------------------------------------------------------

def test_a_label_with_an_inner_nul_round_trips_and_loses_no_point(tmp_path):
    take = _take(labels=["A\x00B", "A", "C  D"])
    out = tmp_path / "nul.c3d"
    write_c3d(take, out)
    back = read_c3d(out)
    assert back.original_labels == take.original_labels and back.labels == take.labels
    np.testing.assert_array_equal(back.positions, take.positions.astype(np.float32))
    again = tmp_path / "nul2.c3d"
    write_c3d(back, again)
    assert read_c3d(again).original_labels == take.original_labels
    assert _ezc3d_frames(out) == 50  # ezc3d reads the file too, every point (checked below)
    ezc3d = pytest.importorskip("ezc3d")
    assert ezc3d.c3d(str(out))["data"]["points"].shape[1] == 3


# --- temporary files -------------------------------------------------------------------------------

def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temporary_name_is_recognisable_and_removed_on_errors(tmp_path, monkeypatch):
    out = tmp_path / "take.c3d"
    seen = []

    def failing_fsync(fd):
        seen.extend(os.listdir(tmp_path))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(c3d_io.os, "fsync", failing_fsync)
    with pytest.raises(C3DError, match="No space left"):
        write_c3d(_take(), out)
    assert seen == [f".take.c3d.mocap-gapfill-{os.getpid()}.tmp"]
    assert os.listdir(tmp_path) == []


def test_keyboard_interrupt_removes_the_temporary_file(tmp_path, monkeypatch):
    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(c3d_io.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_c3d(_take(), tmp_path / "take.c3d")
    assert os.listdir(tmp_path) == []


def test_stale_temporary_files_of_dead_processes_are_removed_by_the_next_write(tmp_path):
    stale = tmp_path / f".old.c3d.mocap-gapfill-{_dead_pid()}.tmp"
    stale.write_bytes(b"x" * 1000)
    alive = tmp_path / f".other.c3d.mocap-gapfill-{os.getppid()}.tmp"  # a running process: kept
    alive.write_bytes(b"y")
    unrelated = tmp_path / ".notes.tmp"
    unrelated.write_bytes(b"z")
    notes = write_c3d(_take(), tmp_path / "new.c3d")
    assert not stale.exists() and alive.exists() and unrelated.exists()
    assert any("temporary file" in note for note in notes)


CHILD_WRITE = """
import sys, numpy as np
sys.path.insert(0, sys.argv[1])
from core import Take
from core.c3d_io import write_c3d
take = Take([f"M{k}" for k in range(60)], np.random.default_rng(0).uniform(1, 9, (150_000, 60, 3)), rate=100.0)
print("ready", flush=True)
write_c3d(take, sys.argv[2])
"""


def _kill_while_writing(folder: Path, sig) -> int:
    """Start a child writing a ~144 MB take; send ``sig`` once its temporary file exists."""
    child = subprocess.Popen([sys.executable, "-c", CHILD_WRITE, str(ROOT), str(folder / "big.c3d")],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    deadline = time.monotonic() + 60
    while not any(".mocap-gapfill-" in name for name in os.listdir(folder)):
        assert child.poll() is None and time.monotonic() < deadline, "the write ended before it was seen"
        time.sleep(0.001)
    child.send_signal(sig)
    return child.wait(timeout=60)


@pytest.mark.slow
@pytest.mark.skipif(os.name == "nt", reason="POSIX signals")
def test_a_real_kill_in_the_middle_of_a_large_write(tmp_path):
    """SIGTERM: Python gets control, the temporary file goes and the process still ends by the
    signal. SIGKILL: nothing can run, the file stays -- and the next write to the folder removes it."""
    assert _kill_while_writing(tmp_path, signal.SIGTERM) == -signal.SIGTERM
    assert os.listdir(tmp_path) == []
    assert _kill_while_writing(tmp_path, signal.SIGKILL) == -signal.SIGKILL
    left = os.listdir(tmp_path)
    assert len(left) == 1 and ".mocap-gapfill-" in left[0]
    write_c3d(_take(), tmp_path / "next.c3d")
    assert os.listdir(tmp_path) == ["next.c3d"]


# --- parameter fidelity ----------------------------------------------------------------------------

def _loadable(paths):
    out = []
    for path in paths:
        try:
            read_c3d(path)
        except C3DError:
            continue
        out.append(path)
    return out


@pytest.mark.parametrize("path", _loadable(FORMATS), ids=lambda p: p.name)
def test_every_parameter_round_trips_exactly(path, tmp_path):
    """Every group and parameter of the input: same name (case), description, lock, type,
    dimensions and value in the output, except those the writer sets by design (WRITER_SET)."""
    out = tmp_path / "out.c3d"
    write_c3d(read_c3d(path), out)
    src, dst = fmt.parse(path), fmt.parse(out)
    for key, group in src.groups.items():
        if key == "ROTATION" and group.params.get("USED") and group.params["USED"].uints()[0] == 0 and src.n_frames > 65535:
            continue
        copy = dst.groups[key]
        assert (copy.name, copy.description, copy.locked) == (group.name, group.description, group.locked)
        for pkey, param in group.params.items():
            new = copy.params[pkey]
            assert (new.name, new.description, new.locked) == (param.name, param.description, param.locked)
            if (key, pkey) not in WRITER_SET and not pkey.startswith(("LABELS", "DESCRIPTIONS")):
                assert (new.type, new.dims, new.data) == (param.type, param.dims, param.data), f"{key}:{pkey}"
            elif (key, pkey) in WRITER_SET:
                assert new.dims == param.dims or param.count != new.count, f"{key}:{pkey} dims"
        added = {(key, p) for p in copy.params} - {(key, p) for p in group.params}
        assert added <= WRITER_SET, added
    assert set(dst.groups) <= set(src.groups) | {"TRIAL", "ANALOG"}


# --- outputs must read back -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    sources = [DATA / "c3d41" / "02_01.c3d", DATA / "formats" / "c3d_org" / "Sample01" / "Eb015pi.c3d",
               DATA / "formats" / "btk" / "FunctionalWalk.c3d"]
    data_dir("formats")
    return [p for s in sources for p in hostile_parameter_files(s, folder)]


def test_hostile_templates_are_repaired_with_a_note_or_refused(hostile, tmp_path):
    written = 0
    for path in hostile:
        try:
            take = read_c3d(path)
        except C3DError:
            continue
        out = tmp_path / path.name
        try:
            notes = write_c3d(take, out)
        except C3DError as error:
            assert str(error).startswith(f"{out}: ") and "\n" not in str(error)
            assert not out.exists() and os.listdir(tmp_path) == [p.name for p in tmp_path.iterdir() if p.suffix == ".c3d"]
            continue
        written += 1
        assert notes and all(note.startswith(f"{out}: ") and "\n" not in note for note in notes), path.name
        back = read_c3d(out)
        np.testing.assert_array_equal(back.positions, take.positions.astype(np.float32).astype(np.float64))
        assert _ezc3d_frames(out) == take.n_frames
    assert written >= 3


def test_analog_used_disagreeing_with_the_header_is_repaired(tmp_path):
    """The case of the issue: ANALOG:USED says 9 channels, the header (and the data) none."""
    path = next(p for p in hostile_parameter_files(data_dir("c3d41") / "02_01.c3d", tmp_path)
                if p.name.endswith("analog_used9.c3d"))
    take = read_c3d(path)
    out = tmp_path / "out.c3d"
    notes = write_c3d(take, out)
    assert any("ANALOG:USED was 9 but the data hold no analog samples" in note for note in notes)
    c3d = fmt.parse(out)
    assert c3d.analog_per_frame == 0 and c3d.param("ANALOG", "USED").uints()[0] == 0
    assert _ezc3d_frames(out) == take.n_frames


def test_analog_rate_nan_without_analog_samples_is_repaired(tmp_path):
    path = next(p for p in hostile_parameter_files(data_dir("c3d41") / "02_01.c3d", tmp_path)
                if p.name.endswith("analog_ratenan.c3d"))
    out = tmp_path / "out.c3d"
    notes = write_c3d(read_c3d(path), out)
    assert any("ANALOG:RATE was nan" in note for note in notes)
    assert np.isfinite(fmt.parse(out).param("ANALOG", "RATE").floats()[0])
    assert _ezc3d_frames(out) == 343


def test_analog_samples_that_fit_no_channel_count_are_refused_before_writing(tmp_path):
    source = data_dir("formats") / "btk" / "FunctionalWalk.c3d"
    c3d = fmt.parse(source)
    assert c3d.analog_per_frame > 1

    def edit(groups):
        groups["ANALOG"].params["USED"] = fmt.int_param("USED", [c3d.analog_per_frame + 1])
        groups["ANALOG"].params["RATE"] = fmt.float_param("RATE", [float("nan")])
    from core.benchmarks.io import _rewrite_parameters
    odd = tmp_path / "odd.c3d"
    _rewrite_parameters(str(source), str(odd), edit)
    take = read_c3d(odd)
    with pytest.raises(C3DError, match="not written: the .* analog samples per frame"):
        write_c3d(take, tmp_path / "out.c3d")
    assert sorted(os.listdir(tmp_path)) == ["odd.c3d"]


def test_labels_the_format_cannot_hold_exactly_still_write(tmp_path):
    """Outer spaces are trimmed on read and characters outside latin-1 become '?': written, not refused."""
    take = _take(labels=[" A ", "Bé", "C✓"])
    out = tmp_path / "odd_labels.c3d"
    write_c3d(take, out)
    assert read_c3d(out).original_labels == ["A", "Bé", "C?"]


def test_a_dangling_symlink_is_replaced_only_when_asked(tmp_path):
    link = tmp_path / "link.c3d"
    link.symlink_to(tmp_path / "nowhere.c3d")
    with pytest.raises(C3DError, match="exists"):
        write_c3d(_take(), link)
    write_c3d(_take(), link, overwrite=True)
    assert read_c3d(link).n_frames == 50
