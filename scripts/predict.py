"""Predict the follower's reaction headlessly and save it (interaction JSON + .blend).

    blender -b -P scripts/predict.py -- --sample --action handshake --output out/
    python scripts/predict.py --input take/skeleton_pos.txt --output out/

Imports the input as Leader/Follower armatures, runs the add-on's Predict Reaction operator
(the same code as the sidebar button) and writes ``<output>/prediction.json`` (the
project's interchange format: the leader and the predicted follower) and
``<output>/prediction.blend``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

from topoformer_blender import headless


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="predict.py",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    headless.add_input_arguments(p)
    headless.add_predict_arguments(p)
    p.add_argument("--output", default="out", help="output folder (default: out/)")
    p.add_argument("--no-blend", action="store_true", help="do not save the .blend")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(headless.script_argv(argv))
    import bpy
    from topoformer_blender import operators

    headless.load_scene(args)
    headless.run_predict(args)
    out = Path(args.output).resolve()
    out.mkdir(parents=True, exist_ok=True)
    leader = operators.leader_object(bpy.context)
    follower = leader.topoformer.partner
    path = headless.write_scene_interaction(
        bpy.context, leader, follower, out / "prediction.json"
    )
    print(f"prediction: {path}")
    if not args.no_blend:
        blend = out / "prediction.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend), check_existing=False)
        print(f"blend: {blend}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
