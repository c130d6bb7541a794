"""Benchmark (not a test): Predict Reaction on a 10-second clip with the shipped checkpoint.

    .venv/bin/python tests/blender/bench_predict.py [--frames 150] [--repeats 3]

Imports a synthetic interaction of ``--frames`` frames at 15 fps (150 = 10 s), then runs
Predict Reaction's work (``operators.predict``: sampling the leader, the model, keying the
follower, the interpenetration metric) with each decoding mode and prints the best wall
time of the whole and of the model alone.  Figures go to docs/addon.md.
"""

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "addon"))
sys.path.insert(0, str(HERE))

import blender_fixtures as fixtures
import bpy
import topoformer_blender


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    topoformer_blender.register()
    from topoformer_blender import operators

    with tempfile.TemporaryDirectory() as tmp:
        path = fixtures.write_interchange(Path(tmp) / "clip.json", frames=args.frames)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
    label = bpy.data.objects["Leader"].topoformer.action_label
    for decoding in ("autoregressive", "parallel"):
        best, best_model = float("inf"), float("inf")
        for _ in range(args.repeats):
            res = operators.predict(bpy.context, action=label, decoding=decoding)
            best = min(best, res["seconds"])
            best_model = min(best_model, res["seconds_model"])
        print(
            f"{decoding}: {args.frames} frames in {best:.3f} s "
            f"(model {best_model:.2f} s), best of {args.repeats}"
        )
    print(f"blender {bpy.app.version_string}")


if __name__ == "__main__":
    main()
