"""Blender tests: the bpy module of the running venv, the checkout registered as the add-on package.

Inside Blender the add-on is ``bl_ext.<repo>.mocap_gapfill``; here a temporary folder holding a
symlink ``mocap_gapfill`` -> checkout root goes on ``sys.path`` and ``addon_utils.enable`` registers
it like a legacy add-on (so its AddonPreferences exist). Nothing here depends on the bpy version:
the same tests run on bpy 4.2 and 5.x (see the Makefile's Blender legs).
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy", reason="the bpy module is not installed in this Python")

ROOT = Path(__file__).resolve().parents[2]
ADDON = "mocap_gapfill"
_LINK_DIR = tempfile.mkdtemp(prefix="mocap_gapfill_addon_")
os.symlink(ROOT, os.path.join(_LINK_DIR, ADDON))
sys.path.insert(0, _LINK_DIR)
# The prior cache of these tests never goes to the user's Blender config.
os.environ.setdefault("MOCAP_GAPFILL_PRIOR_DIR", tempfile.mkdtemp(prefix="mocap_gapfill_prior_"))


def _enable():
    import addon_utils

    module = sys.modules.get(ADDON)
    if module is None or bpy.context.preferences.addons.get(ADDON) is None:
        module = addon_utils.enable(ADDON, default_set=True, handle_error=_raise)
    return module


def _raise(error):
    raise error


@pytest.fixture(scope="session")
def addon():
    """The add-on package (registered once per session)."""
    module = _enable()
    assert hasattr(bpy.ops.mocap_gapfill, "import_c3d"), "the add-on did not register its operators"
    return module


@pytest.fixture
def scene(addon):
    """An empty scene, the add-on registered."""
    bpy.ops.wm.read_homefile(use_empty=True)
    _enable()
    for action in list(bpy.data.actions):
        bpy.data.actions.remove(action)
    return bpy.context.scene


@pytest.fixture
def prior_dir(tmp_path, monkeypatch):
    path = tmp_path / "prior"
    monkeypatch.setenv("MOCAP_GAPFILL_PRIOR_DIR", str(path))
    return path


def run_op(op, **kwargs):
    """Call an operator; an ERROR report makes bpy.ops raise RuntimeError (message = the report)."""
    return op(**kwargs)


def assert_error_report(excinfo, *words):
    """The RuntimeError bpy.ops raised carries the operator's one-line report, not a Python traceback."""
    text = str(excinfo.value)
    assert "Traceback" not in text and "Python:" not in text, text
    for word in words:
        assert word.lower() in text.lower(), text


def data_file(*parts) -> Path:
    path = ROOT.parent.joinpath("shared", "data", *parts)
    if not path.exists():
        pytest.skip(f"real data not found: {path} (place the shared data folder beside the checkout)")
    return path


@pytest.fixture
def squat(scene, addon):
    """real_gaps/squat.c3d imported; its root."""
    path = data_file("real_gaps", "squat.c3d")
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    return scene.mocap_gapfill.take


def select_markers(addon, root, labels) -> None:
    """Select exactly the markers named ``labels`` of ``root``'s take, the first one active."""
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    objects = {o[addon.scene.take_data.LABEL]: o for o in addon.scene.take_data.markers(root)}
    for label in labels:
        objects[label].select_set(True)
    if labels:
        bpy.context.view_layer.objects.active = objects[labels[0]]


def forbid_disk(monkeypatch, *also) -> None:
    """Make the file-system calls a draw could make (and the ``(owner, name)`` pairs in ``also``)
    raise, for tests that drawing reads nothing from the disk."""
    def no_disk(*args, **kwargs):
        raise AssertionError("disk access while drawing")

    for name in ("isfile", "exists", "getsize", "isdir"):
        monkeypatch.setattr(os.path, name, no_disk)
    monkeypatch.setattr(os, "stat", no_disk)
    for owner, name in also:
        monkeypatch.setattr(owner, name, no_disk)
