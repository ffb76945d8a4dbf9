"""Make the installed extension importable as ``mocap_gapfill``, the package name the checkout's scripts use.

    blender -b --python scripts/use_installed_extension.py --python scripts/bench_blender.py -- --repeats 5

Inside Blender the extension is ``bl_ext.<repo>.mocap_gapfill``; scripts written for the bpy module
import ``mocap_gapfill.core`` and ``mocap_gapfill.operators``. This aliases the already imported
modules of the enabled extension under that name, so such a script patches and times the very
operators Blender runs (not a second copy of the add-on).
"""
import sys

import bpy  # noqa: F401  (run inside Blender)

PACKAGE = "mocap_gapfill"

installed = sorted(name for name in sys.modules if name.startswith("bl_ext.") and name.endswith("." + PACKAGE))
if not installed:
    print(f"error: the {PACKAGE} extension is not installed and enabled in this Blender", file=sys.stderr)
    sys.exit(2)
prefix = installed[0]
for name, module in list(sys.modules.items()):
    if name == prefix or name.startswith(prefix + "."):
        sys.modules[PACKAGE + name[len(prefix):]] = module
