"""Speed of the workflow handlers (docs/speed.md#in-blender): does keeping the gap list true slow playback?

    .venv/bin/python scripts/bench_workflow.py [--repeats 7] [--source ../shared/data/real_gaps/squat.c3d]

Printed as medians of ``--repeats`` runs, each figure beside its baseline measured in the same run:
1. playback: how often ``depsgraph_update_post`` (the list watcher's trigger) runs during 250
   consecutive ``scene.frame_set`` calls, and their time with the add-on's handlers
   (``ui.list_watch``) registered and with them removed;
2. a hand edit: deleting one key of one marker and ``view_layer.update()``, with the handlers (they
   notice the change and rebuild the list) and without (the list stays stale);
3. the overlay: ``ui.overlay.geometry`` for 5 selected markers, 60 frames either side, per redraw
   (tracks cached) and on the first redraw after a key change (tracks read again).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "scripts"), str(ROOT)]
from batch_fill import ensure_addon  # noqa: E402
from core.benchmarks import median_time  # noqa: E402


def timed(function, repeats: int) -> float:
    """Median seconds of ``function()`` over ``repeats`` runs."""
    return median_time(function, repeats)[0]


def without_handlers(watch, function):
    watch.unregister()
    try:
        return function()
    finally:
        watch.register()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "real_gaps" / "squat.c3d")
    args = parser.parse_args(argv)
    if not args.source.is_file():
        print(f"{args.source}: not found (the shared data folder beside the checkout)")
        return 1
    ensure_addon()
    import mocap_gapfill

    td = mocap_gapfill.scene.take_data
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(args.source))
    root = bpy.context.scene.mocap_gapfill.take
    print(f"bpy {bpy.app.version_string}; {args.source.name}: {td.n_frames(root)} frames, "
          f"{len(td.labels(root))} markers; medians of {args.repeats} runs; load {os.getloadavg()[0]:.2f}")
    bench_playback(mocap_gapfill, args.repeats)
    bench_hand_edit(mocap_gapfill, td.markers(root), args.repeats)
    bench_overlay(mocap_gapfill, td.markers(root), args.repeats)
    return 0


def bench_playback(addon, repeats: int) -> None:
    """250 frames of playback: how often the list watcher's trigger fires, and the time with and
    without the add-on's handlers."""
    scene = bpy.context.scene
    first = scene.frame_start

    def play():
        for frame in range(first, first + 250):
            scene.frame_set(frame)

    fired = []

    def count(scene_, depsgraph):
        fired.append(1)

    bpy.app.handlers.depsgraph_update_post.append(count)
    play()
    bpy.app.handlers.depsgraph_update_post.remove(count)
    print(f"depsgraph_update_post calls during those 250 frames: {len(fired)}")
    with_h = timed(play, repeats)
    without = without_handlers(addon.ui.list_watch, lambda: timed(play, repeats))
    print(f"playback, 250 frames: {with_h * 1e3:.1f} ms with the handlers, {without * 1e3:.1f} ms without "
          f"(ratio {with_h / without:.3f})")


def bench_hand_edit(addon, markers, repeats: int) -> None:
    """One key deleted by hand and the view layer updated, with and without the list rebuild."""
    state = {"frame": bpy.context.scene.frame_start + 1000}

    def edit():
        obj = markers[5]
        state["frame"] += 1
        for axis in range(3):
            points = addon.scene.anim_compat.find_fcurve(obj, "location", axis).keyframe_points
            hit = [p for p in points if p.co[0] == state["frame"]]
            if hit:
                points.remove(hit[0])
        bpy.context.view_layer.update()

    edit_with = timed(edit, repeats)
    edit_without = without_handlers(addon.ui.list_watch, lambda: timed(edit, repeats))
    print(f"hand edit (1 key deleted + view layer update): {edit_with * 1e3:.1f} ms with the list rebuilt, "
          f"{edit_without * 1e3:.1f} ms without handlers (ratio {edit_with / edit_without:.2f})")


def bench_overlay(addon, markers, repeats: int) -> None:
    """The overlay's geometry for 5 selected markers: per redraw, and right after a key change."""
    overlay, watch, scene = addon.ui.overlay, addon.ui.list_watch, bpy.context.scene
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in markers[:5]:
        obj.select_set(True)
    scene.mocap_gapfill.show_overlay = True
    scene.frame_set(scene.frame_start + 500)
    overlay.geometry(bpy.context)
    cached = timed(lambda: overlay.geometry(bpy.context), repeats)

    def fresh():
        watch.generation += 1
        overlay.geometry(bpy.context)

    reread = timed(fresh, repeats)
    print(f"overlay geometry, 5 markers x 121 frames: {cached * 1e3:.2f} ms per redraw, "
          f"{reread * 1e3:.2f} ms after a key change (tracks read again)")


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]))
