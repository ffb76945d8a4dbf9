"""A prior cache is untrusted: a deflate bomb (a small .npz whose compressed member declares a
gigabyte of positions) is refused from its declared sizes, in one line, before anything is
decompressed -- measured as the peak memory of the child process that loads it."""
import io
import os
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from core.prior import build_prior, load_prior, save_prior
from tests.test_prior import synthetic_take

ROOT = Path(__file__).resolve().parents[1]
BOMB_BYTES = 2 ** 30  # what the bomb expands to

# VmHWM, not ru_maxrss: Linux carries ru_maxrss across exec, so a child of a large pytest process
# would report the parent's peak.
PEAK = """
import sys
sys.path.insert(0, sys.argv[1])
from core.__main__ import main
code = main(["prior", "info", sys.argv[2]])
hwm = next(line for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(code, int(hwm.split()[1]) // 1024)
"""


class _ZerosCompressor:
    """Deflate of the zero chunks the bomb is written in: one chunk compressed once, then (after a
    full flush the compressor holds no history) the same bytes for every chunk -- seconds saved."""

    def __init__(self, chunk: bytes):
        self.chunk, self.engine = chunk, zlib.compressobj(9, zlib.DEFLATED, -15)
        self.block = self.engine.compress(chunk) + self.engine.flush(zlib.Z_FULL_FLUSH)

    def compress(self, data):
        if data is self.chunk:
            return self.block
        return self.engine.compress(data) + self.engine.flush(zlib.Z_FULL_FLUSH)

    def flush(self, *mode):
        return self.engine.flush()


def _bomb(good: Path, path: Path, monkeypatch) -> Path:
    """The members of a good cache, but a deflated positions.npy of BOMB_BYTES zeros."""
    with np.load(good, allow_pickle=False) as data:
        members = {name: data[name] for name in data.files}
    markers = members["positions"].shape[1]
    frames = BOMB_BYTES // (markers * 3 * 4)
    chunk = bytes(2 ** 24)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in (("clips", np.array([0, frames], dtype=members["clips"].dtype)),
                            ("rates", members["rates"][:1]), ("manifest", members["manifest"])):
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, value)
            archive.writestr(name + ".npy", buffer.getvalue())
        monkeypatch.setattr(zipfile, "_get_compressor", lambda *args: _ZerosCompressor(chunk))
        with archive.open("positions.npy", "w", force_zip64=True) as stream:
            np.lib.format.write_array_header_1_0(
                stream, {"descr": "<f4", "fortran_order": False, "shape": (frames, markers, 3)})
            left = frames * markers * 3 * 4
            while left:
                stream.write(chunk if left >= len(chunk) else bytes(left))
                left -= min(left, len(chunk))
    return path


@pytest.mark.skipif(sys.platform != "linux", reason="/proc/self/status (Linux)")
def test_a_deflate_bomb_is_refused_without_allocating_it(tmp_path, monkeypatch):
    good = tmp_path / "good.npz"
    save_prior(build_prior([synthetic_take(seed=1)]), good)
    bomb = _bomb(good, tmp_path / "bomb.npz", monkeypatch)
    assert os.path.getsize(bomb) < 3 * 2 ** 20  # a ~1 MB file
    done = subprocess.run([sys.executable, "-c", PEAK, str(ROOT), str(bomb)], capture_output=True, text=True,
                          timeout=300)
    code, peak_mb = (int(v) for v in done.stdout.strip().splitlines()[-1].split())
    lines = done.stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith(f"error: {bomb}: not a prior cache")
    assert "bomb" in lines[0]
    assert peak_mb < 400, f"peak RSS {peak_mb} MB"
    with pytest.raises(ValueError, match="bomb"):
        load_prior(bomb)
