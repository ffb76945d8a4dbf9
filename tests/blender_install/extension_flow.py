"""Child process of test_extension_install.py (BLENDER_USER_RESOURCES is set before bpy is imported).

    python extension_flow.py ZIP TAKE.c3d OUT.c3d METHOD

Installs the extension zip into the user resources, enables it, runs import -> fill -> export through
bpy.ops and prints one line `RESULT {json}`. scipy, threadpoolctl and ezc3d are hidden from the test virtualenv so that
only copies unpacked from the zip's wheels can be imported: the test proves that the packed scipy wheel
works, and that the add-on needs no ezc3d (the zip carries none, and every attempt to import it is logged).
"""
import importlib.machinery
import json
import os
import sys

HIDDEN = ("scipy", "threadpoolctl", "ezc3d")
VENV_SITE = {os.path.realpath(p) for p in sys.path if p.endswith("site-packages")}


class OnlyExtensionWheels:
    """Finds scipy/ezc3d anywhere on sys.path except the virtualenv's site-packages; logs each lookup."""

    def __init__(self):
        self.lookups = []

    def find_spec(self, name, path=None, target=None):
        if name not in HIDDEN:
            return None
        self.lookups.append(name)
        dirs = [p for p in sys.path if os.path.realpath(p) not in VENV_SITE]
        spec = importlib.machinery.PathFinder.find_spec(name, dirs)
        if spec is None:
            raise ModuleNotFoundError(f"{name} is not installed from the extension's wheels", name=name)
        return spec


def main(zip_path, take_path, out_path, method):
    finder = OnlyExtensionWheels()
    sys.meta_path.insert(0, finder)
    import bpy
    import addon_utils  # importable once bpy is

    module = "bl_ext.user_default.mocap_gapfill"
    result = {"blender": bpy.app.version_string, "user_resources": bpy.utils.resource_path('USER')}
    result["install"] = sorted(bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True))
    result["enabled"] = module in bpy.context.preferences.addons
    result["loaded"] = bool(addon_utils.check(module)[1])
    result["addon_file"] = sys.modules[module].__file__
    result["import"] = sorted(bpy.ops.mocap_gapfill.import_c3d(filepath=take_path))
    result["fill"] = sorted(bpy.ops.mocap_gapfill.fill_gaps(method=method, scope='ALL'))
    result["export"] = sorted(bpy.ops.mocap_gapfill.export_c3d(filepath=out_path))
    # Before anything here imports it: did Blender or the add-on ever try to import ezc3d?
    result["ezc3d_lookups"] = finder.lookups.count("ezc3d")
    result["ezc3d_in_sys_modules"] = "ezc3d" in sys.modules
    import scipy
    result["scipy"] = scipy.__file__
    import threadpoolctl
    result["threadpoolctl"] = threadpoolctl.__file__
    try:
        import ezc3d
        result["ezc3d"] = ezc3d.__file__
    except ModuleNotFoundError:
        result["ezc3d"] = None
    print("RESULT " + json.dumps(result), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:5])
