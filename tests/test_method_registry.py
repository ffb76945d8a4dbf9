"""Fill methods declared by name and imported on first use (core.fill.MethodRegistry)."""
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_import_core_loads_no_fill_method_and_the_first_use_loads_one():
    proc = _run("""
        import sys
        import core
        assert not any(m.startswith("core.methods.") for m in sys.modules), sorted(sys.modules)
        assert "scipy" not in sys.modules and "pca" in core.METHODS and "linear" in list(core.METHODS)
        core.METHODS["linear"]
        assert "core.methods.linear" in sys.modules and "core.methods.pca" not in sys.modules
        print("ok")
    """)
    assert proc.stdout.strip() == "ok", proc.stderr


def test_threads_asking_for_methods_first_together_all_get_them():
    """Events on a thread pool may be the first to use a method at the same moment: each thread gets
    it (a thread waiting for another's import found the name no longer declared: KeyError)."""
    proc = _run("""
        import threading
        from core.fill import METHODS
        names = list(METHODS)
        start, errors = threading.Barrier(8), []

        def ask():
            start.wait()
            try:
                for name in names:
                    assert METHODS[name].name == name
            except Exception as error:
                errors.append(repr(error))

        threads = [threading.Thread(target=ask) for _ in range(8)]
        threads.append(METHODS.import_in_background())
        for thread in threads[:8]:
            thread.start()
        for thread in threads:
            thread.join()
        print(errors or "ok")
    """)
    assert proc.stdout.strip() == "ok", proc.stdout + proc.stderr
