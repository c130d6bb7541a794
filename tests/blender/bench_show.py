"""Benchmark (not a test): Show Interpenetrations and Export of an unchanged pair, sampled
every time (the code before the sampling cache) against the cache, alternated in one run.

    .venv/bin/python tests/blender/bench_show.py [--frames 1000] [--rounds 3]

Imports an interpenetrating Kinect-15 pair of ``--frames`` frames, then per round times:
Show Interpenetrations and the GLB export with every call sampling the scene (the old path:
``scene.sample_joints``), then the same with the cache warm (``sample_joints_cached``),
plus the cost of the sampling-state digest alone and of a cache miss. Figures go to
docs/addon.md ("Measured").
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
import numpy as np
import topoformer_blender


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    topoformer_blender.register()
    from topoformer_blender import io_export, operators, scene

    cached = scene.sample_joints_cached

    def uncached(context, objects, frames):
        return scene.sample_joints(context, objects, frames), False

    with tempfile.TemporaryDirectory() as tmp:
        path = fixtures.write_interchange(
            Path(tmp) / "long.json", frames=args.frames, overlap=True
        )
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
        context = bpy.context
        leader = bpy.data.objects["Leader"]
        follower = bpy.data.objects["Follower"]
        frames = np.arange(context.scene.frame_start, context.scene.frame_end + 1)
        glb = str(Path(tmp) / "out.glb")

        def show_and_export():
            t0 = time.perf_counter()
            shown = operators.show_interpenetrations(context)
            t1 = time.perf_counter()
            exported = io_export.export_glb(context, glb)
            t2 = time.perf_counter()
            return t1 - t0, t2 - t1, shown, exported

        for r in range(args.rounds):
            scene.sample_joints_cached = uncached
            old_show, old_export, old_res, _ = show_and_export()
            scene.sample_joints_cached = cached
            scene.clear_sampling_cache()
            miss_show, _, _, _ = show_and_export()  # the first Show fills the cache
            new_show, new_export, new_res, exported = show_and_export()
            t_state = time.perf_counter()
            scene.sampling_state(context, [leader, follower], frames)
            state = time.perf_counter() - t_state
            assert new_res["cached"] and exported["cached"], "the cache was not used"
            for key in ("leader", "follower", "pair_flags"):
                assert np.array_equal(old_res[key], new_res[key]), key
            print(
                f"round {r + 1}: Show {old_show:.3f} s → {new_show:.3f} s "
                f"(ratio {new_show / old_show:.2f}); Export {old_export:.3f} s → "
                f"{new_export:.3f} s (ratio {new_export / old_export:.2f}); a cache miss "
                f"(state + sampling) {miss_show:.3f} s; state digest alone {state:.4f} s"
            )
        print(
            f"{args.frames} frames, 2 people, kinect15, {args.rounds} rounds; "
            f"flagged person-frames {int(new_res['leader'].any(axis=1).sum())}"
        )
    print(f"blender {bpy.app.version_string}")


if __name__ == "__main__":
    main()
