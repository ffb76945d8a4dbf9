"""``import core`` loads the data model only; the fill machinery and the C3D reader load on first use,
and the package's public names mean what they always meant."""
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> str:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    return proc.stdout.strip() + proc.stderr


def test_import_core_loads_neither_the_fill_machinery_nor_the_c3d_reader():
    out = _run("""
        import sys
        import core
        loaded = {"core.fill", "core.c3d_io", "core.c3d_format", "core.methods"} & set(sys.modules)
        assert not loaded, sorted(loaded)
        print("ok")
    """)
    assert out == "ok", out


def test_the_public_names_load_on_first_use():
    out = _run("""
        import core
        from core import FillSettings, METHODS, fill, read_c3d, write_c3d
        import core.fill as fill_module_name  # the package's name `fill` is the function
        import sys
        assert callable(fill) and fill is sys.modules["core.fill"].fill and fill_module_name is fill
        assert core.fill is fill and core.read_c3d is read_c3d and core.METHODS is METHODS
        assert list(METHODS)[-1] == "auto" and set(core.__all__) <= set(dir(core))
        print("ok")
    """)
    assert out == "ok", out


def test_core_fill_is_the_function_whichever_way_the_fill_module_was_first_imported():
    for first in ("from core.fill import METHODS", "import core.fill", "import core.cli.fill",
                  "from core import methods"):
        out = _run(f"""
            {first}
            import core
            from core import fill
            assert fill is core.fill and callable(fill) and fill.__module__ == "core.fill", fill
            assert "auto" in core.METHODS
            print("ok")
        """)
        assert out == "ok", (first, out)


def test_an_unknown_name_is_an_attribute_error():
    out = _run("""
        import core
        try:
            core.no_such_name
        except AttributeError as error:
            print("ok" if "no_such_name" in str(error) else error)
    """)
    assert out == "ok", out
