"""Benchmark (not a test): import a 10,000-frame interaction, predict-style keying time.

    .venv/bin/python tests/blender/bench_import.py [--frames 10000]

Prints the wall time of the import operator (read + armatures + limbs + keyframes) and of
sampling the joints back (frame_set per frame).  Figures go to docs/addon.md.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "addon"))
sys.path.insert(0, str(HERE))

import blender_fixtures as fixtures
import bpy
import topoformer_blender


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=10_000)
    p.add_argument("--layout", default="kinect15", choices=["kinect15"])
    args = p.parse_args()
    topoformer_blender.register()
    from topoformer_blender import scene

    with tempfile.TemporaryDirectory() as tmp:
        path = fixtures.write_interchange(Path(tmp) / "long.json", frames=args.frames)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        t0 = time.perf_counter()
        bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
        t1 = time.perf_counter()
    leader = bpy.data.objects["Leader"]
    n = min(args.frames, 300)
    t2 = time.perf_counter()
    scene.sample_joints(bpy.context, [leader], range(1, n + 1))
    t3 = time.perf_counter()
    print(f"import {args.frames} frames (2 people, {args.layout}): {t1 - t0:.3f} s")
    print(f"sample {n} frames of the leader (frame_set + foreach_get): {t3 - t2:.3f} s")
    # Why sample_joints hides the limb meshes while it samples: frame_set with the limbs
    # visible against hidden, alternated in one run (best of 3 each).
    limbs = [o for o in bpy.context.view_layer.objects if "topoformer_chain" in o]
    frames = range(1, min(args.frames, 3000) + 1)
    best = {True: float("inf"), False: float("inf")}
    for _ in range(3):
        for hidden in (False, True):
            for limb in limbs:
                limb.hide_viewport = hidden
            t = time.perf_counter()
            for f in frames:
                bpy.context.scene.frame_set(f)
            best[hidden] = min(best[hidden], time.perf_counter() - t)
    for limb in limbs:
        limb.hide_viewport = False
    print(
        f"frame_set over {len(frames)} frames: limbs visible {best[False]:.3f} s, hidden "
        f"{best[True]:.3f} s (ratio {best[True] / best[False]:.2f})"
    )
    print(f"blender {bpy.app.version_string}")


if __name__ == "__main__":
    main()
