"""Reload Scripts (F3) runs every submodule's new code: the add-on copied into a user scripts folder,
enabled, one submodule edited on disk, then Blender's script reload (in a child process: the reload
re-registers every add-on, which this session's tests must not see)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

from .conftest import ROOT

PROBE = r'''
import pathlib, sys
import bpy
import addon_utils

addon_utils.enable("mocap_gapfill", default_set=True, handle_error=lambda error: (_ for _ in ()).throw(error))
print("BEFORE", bpy.types.MOCAP_GAPFILL_OT_fill_gaps.bl_label)
package = pathlib.Path(sys.modules["mocap_gapfill"].__file__).parent
for path, old, new in ((package / "operators" / "fill.py", 'bl_label = "Fill Gaps"', 'bl_label = "Fill Gaps (new)"'),
                       (package / "scene" / "gap_list.py", "def observed_gaps(root):", "NEW_CODE = 1\n\n\ndef observed_gaps(root):")):
    path.write_text(path.read_text().replace(old, new, 1))
bpy.utils.load_scripts(reload_scripts=True)  # what Reload Scripts (F3) runs
print("AFTER", bpy.types.MOCAP_GAPFILL_OT_fill_gaps.bl_label)
print("NEW_CODE", getattr(sys.modules["mocap_gapfill.scene.gap_list"], "NEW_CODE", None))
print("OPERATORS", hasattr(bpy.ops.mocap_gapfill, "import_c3d"), hasattr(bpy.types.Scene, "mocap_gapfill"), flush=True)
# bpy 4.2 as a Python module crashes at interpreter exit after any script reload, with no add-on
# enabled too; the probe has said all it has to say, so it leaves without the module's teardown.
import os
os._exit(0)
'''


def test_reload_scripts_runs_the_new_code_of_every_submodule(tmp_path):
    scripts = tmp_path / "scripts"
    package = scripts / "addons" / "mocap_gapfill"
    package.mkdir(parents=True)
    for name in ("__init__.py", "blender_manifest.toml"):
        shutil.copy(ROOT / name, package / name)
    for name in ("core", "operators", "scene", "ui"):
        shutil.copytree(ROOT / name, package / name, ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "probe.py").write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"BLENDER_USER_SCRIPTS": str(scripts)}
    proc = subprocess.run([sys.executable, str(tmp_path / "probe.py")], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env=env)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "BEFORE Fill Gaps\n" in proc.stdout, out[-3000:]
    assert "AFTER Fill Gaps (new)\n" in proc.stdout, out[-3000:]  # a submodule two levels down
    assert "NEW_CODE 1\n" in proc.stdout and "OPERATORS True True\n" in proc.stdout, out[-3000:]
    assert "Traceback" not in out and "failed" not in out, out[-3000:]
