"""Tasks for tests/test_batch.py that run on Dask workers (importable there as ``tests.batch_helpers``)."""
import os
import signal
from pathlib import Path

from core.batch import fill_task


def kill_worker_once(job, method, prior=None, settings=None):
    """``fill_task``, except that the first attempt at the first file (by name) kills its own worker
    process after leaving a half-written temporary file, as a machine dying mid-write would.
    The marker file beside OUT_DIR makes it happen once."""
    out_dir = Path(job.output).parents[len(Path(job.relative).parts) - 1]
    marker = out_dir.parent / "killed-once"
    if job.relative == "a.c3d" and not marker.exists():
        marker.write_text(str(os.getpid()))
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / ".a.c3d.half.tmp").write_bytes(b"\x02\x50" + bytes(4000))
        os.kill(os.getpid(), signal.SIGKILL)
    return fill_task(job, method, prior, settings)
