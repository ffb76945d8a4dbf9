"""Hostile input through the Blender operators (issues 12 and 15): a failed import leaves the scene
exactly as it was, every refusal is the reader's one line naming the file, labels Blender cannot
use as names still round-trip, and empty error messages do not break the reports.

The corrupt files are generated here, in tmp, from the real files of ../shared/data/formats
(truncated, bytes flipped, with a fixed seed); nothing hostile is committed."""
from __future__ import annotations

import dataclasses
import random

import bpy
import numpy as np
import pytest

from .conftest import assert_error_report, data_file


def scene_state() -> dict:
    """What an import may change, in comparable form."""
    scene = bpy.context.scene
    settings = scene.mocap_gapfill
    layer = bpy.context.view_layer
    return {
        "objects": sorted(o.name for o in bpy.data.objects),
        "actions": sorted(a.name for a in bpy.data.actions),
        "collections": sorted(c.name for c in bpy.data.collections),
        "render": (scene.render.fps, scene.render.fps_base),
        "frames": (scene.frame_start, scene.frame_end, scene.frame_current),
        "selected": sorted(o.name for o in layer.objects if o.select_get()),
        "active": layer.objects.active.name if layer.objects.active else None,
        "take": settings.take.name if settings.take else None,
        "gaps": [(g.marker, g.start, g.stop, g.status) for g in settings.gaps],
    }


@pytest.fixture
def busy_scene(scene):
    """A scene with a take already in it, its gap list shown, and another object selected."""
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    other = bpy.data.objects.new("Someone Else", None)
    scene.collection.objects.link(other)
    other.select_set(True)
    bpy.context.view_layer.objects.active = other
    scene.frame_current = 17
    return scene


def _trial_file(tmp_path, first: int):
    """A real 41-marker take whose TRIAL:ACTUAL_START/END_FIELD put it at frame ``first`` (ezc3d)."""
    ezc3d = pytest.importorskip("ezc3d")
    c3d = ezc3d.c3d(str(data_file("c3d41", "02_01.c3d")))
    frames = c3d["data"]["points"].shape[2]
    last = first + frames - 1
    c3d.add_parameter("TRIAL", "ACTUAL_START_FIELD", [first & 0xFFFF, first >> 16])
    c3d.add_parameter("TRIAL", "ACTUAL_END_FIELD", [last & 0xFFFF, last >> 16])
    path = tmp_path / f"trial_{first}.c3d"
    c3d.write(str(path))
    return path


def test_a_take_beyond_blenders_frame_range_is_refused_and_leaves_nothing(busy_scene, tmp_path):
    """TRIAL:ACTUAL_START_FIELD = 2147483647 used to fail setting the scene's range and leave 42 objects."""
    path = _trial_file(tmp_path, 2147483647)
    before = scene_state()
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    assert_error_report(excinfo, path.name, "frame range", "Start Frame")
    assert "failed" not in str(excinfo.value)
    assert scene_state() == before
    # Keyed from a chosen Start Frame it imports.
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path), use_file_frames=False, start_frame=1) == {'FINISHED'}


def test_a_failure_part_way_puts_the_scene_back(busy_scene, addon, monkeypatch):
    """Whatever fails after the first object is made, the import leaves the scene exactly as it was."""
    before = scene_state()
    import_c3d = addon.operators.import_c3d

    def broken(context, obj):
        raise ZeroDivisionError("simulated failure after the scene range was set")

    monkeypatch.setattr(import_c3d, "select_only", broken)
    with pytest.raises(RuntimeError) as excinfo:
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("c3d41", "02_01.c3d")), set_scene=True)
    assert_error_report(excinfo, "simulated failure")
    assert scene_state() == before

    calls = []
    write_visibility = addon.scene.take_data._write_visibility

    def fails_on_the_tenth_marker(*args, **kwargs):
        calls.append(1)
        if len(calls) == 10:
            raise MemoryError("simulated out of memory")
        return write_visibility(*args, **kwargs)

    monkeypatch.setattr(addon.scene.take_data, "_write_visibility", fails_on_the_tenth_marker)
    with pytest.raises(RuntimeError):
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("c3d41", "02_01.c3d")))
    assert scene_state() == before


def _corrupt_corpus(tmp_path, per_file: int = 4) -> list:
    """Truncated and byte-flipped copies of the real format files, plus the huge TRIAL start."""
    rng = random.Random(15)
    sources = sorted(data_file("formats").rglob("*.c3d"))
    sources = [p for p in sources if p.stat().st_size < 600_000][:12]
    out = []
    for source in sources:
        data = source.read_bytes()
        for k in range(per_file):
            broken = bytearray(data)
            if k % 2 == 0:  # truncated: inside the header, the parameters or the data
                broken = broken[:rng.randrange(1, len(broken))]
            else:           # a few bytes of the header or parameter section replaced
                end = min(len(broken), 512 * max(2, broken[0] + 2))
                for _ in range(rng.randrange(1, 12)):
                    broken[rng.randrange(0, end)] = rng.randrange(256)
            path = tmp_path / f"{source.stem}_{k}.c3d"
            path.write_bytes(bytes(broken))
            out.append(path)
    out.append(_trial_file(tmp_path, 2147483647))
    return out


def test_corrupt_files_import_or_are_refused_in_one_line_leaving_the_scene(busy_scene, tmp_path, capfd):
    corpus = _corrupt_corpus(tmp_path)
    refused = 0
    for path in corpus:
        before = scene_state()
        try:
            result = bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
        except RuntimeError as error:
            refused += 1
            text = str(error).strip()
            assert len(text.splitlines()) == 1 and path.name in text, text
            assert "Import C3D failed" not in text, f"{path.name} reached the catch-all: {text}"
            assert scene_state() == before, f"{path.name}: the failed import changed the scene"
        else:
            assert result == {'FINISHED'}
            for obj in list(bpy.context.scene.mocap_gapfill.take.children) + [bpy.context.scene.mocap_gapfill.take]:
                bpy.data.objects.remove(obj)
    assert refused > 0, "the corpus must hold files the reader refuses"
    assert "Traceback" not in capfd.readouterr().err


def _odd_labels_file(tmp_path, core):
    take = core.read_c3d(str(data_file("c3d41", "02_01.c3d")))
    labels = list(take.labels)
    labels[0] = "L" * 70             # longer than Blender's 63-byte names
    labels[1] = "L" * 63 + "X"       # the same first 63 bytes as no other label but the one above
    labels[2] = "A\x00B"             # an inner NUL
    positions = take.positions.copy()
    positions[100:120, :3] = np.nan
    odd = dataclasses.replace(take, labels=labels, original_labels=labels, positions=positions, source_path=None)
    path = tmp_path / "odd_labels.c3d"
    core.write_c3d(odd, str(path))
    return path, labels


def test_labels_blender_cannot_name_still_fill_and_round_trip(scene, addon, tmp_path):
    """A label over 63 bytes used to make the fill fail (an IDProperty name) and leave keys behind; a
    label with an inner NUL lost its fill record."""
    core = addon.core
    path, labels = _odd_labels_file(tmp_path, core)
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    settings = scene.mocap_gapfill
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    odd = [g for g in settings.gaps if g.marker_index < 3]
    assert len(odd) == 3 and all(g.status == 'FILLED' and g.method == "linear" for g in odd)
    root = settings.take
    records = addon.scene.take_data.fill_records(root)
    assert sum(r["method"] == "linear" for r in records.values()) == 3  # + 02_01's own residual-0 sample
    settings.is_refreshing = True
    settings.gap_index = next(k for k, g in enumerate(settings.gaps) if g.marker_index == 2)
    settings.is_refreshing = False
    assert bpy.ops.mocap_gapfill.remove_fill(scope='SELECTED_GAP') == {'FINISHED'}
    assert [g.status for g in settings.gaps if g.marker_index == 2] == ['UNFILLED']
    out = tmp_path / "odd_labels_out.c3d"
    assert bpy.ops.mocap_gapfill.export_c3d(filepath=str(out)) == {'FINISHED'}
    back = core.read_c3d(str(out))
    assert list(back.labels) == labels and list(back.original_labels) == labels


def test_a_fill_whose_write_back_fails_leaves_no_keys(scene, addon, monkeypatch):
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    root = scene.mocap_gapfill.take
    take_data = addon.scene.take_data
    rewrite = take_data.rewrite
    calls = []

    def fails_on_the_third_marker(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise MemoryError("simulated out of memory")
        return rewrite(*args, **kwargs)

    monkeypatch.setattr(take_data, "rewrite", fails_on_the_third_marker)
    with pytest.raises(RuntimeError):
        bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    monkeypatch.setattr(take_data, "rewrite", rewrite)
    assert take_data.key_masks(root)[1].sum() == 0, "GENERATED keys left behind"
    assert take_data.fill_records(root) == {}


@pytest.mark.parametrize("where", ["export", "build_prior"])
def test_an_empty_error_message_is_still_one_line(scene, addon, tmp_path, prior_dir, monkeypatch, where):
    """The export and build-prior reports took ``splitlines()[0]`` of the message: IndexError on ''."""
    if where == "export":
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("c3d41", "02_01.c3d")))
        monkeypatch.setattr(addon.operators.export_c3d, "write_c3d",
                            lambda *a, **k: (_ for _ in ()).throw(addon.core.C3DError("")))
        with pytest.raises(RuntimeError) as excinfo:
            bpy.ops.mocap_gapfill.export_c3d(filepath=str(tmp_path / "out.c3d"))
        assert_error_report(excinfo, "out.c3d: C3DError")
    else:
        prefs = bpy.context.preferences.addons[addon.__name__].preferences
        prefs.library_folders.clear()
        prefs.library_folders.add().path = str(data_file("c3d41"))
        monkeypatch.setattr(addon.core.prior, "update_prior", lambda *a, **k: (_ for _ in ()).throw(ValueError("")))
        with pytest.raises(RuntimeError) as excinfo:
            bpy.ops.mocap_gapfill.build_prior()
        assert_error_report(excinfo, "prior not built: ValueError")
    assert "failed" not in str(excinfo.value) and "IndexError" not in str(excinfo.value)
