"""Predict the follower's reaction headlessly and save it (interaction JSON + .blend).

    blender -b -P scripts/predict.py -- --sample --action 05-shaking-hands --output out/
    python scripts/predict.py --input take/skeleton_pos.txt --action 05-shaking-hands --output out/

Imports the input as Leader/Follower armatures, runs the add-on's Predict Reaction operator
(the same code as the sidebar button) and writes ``<output>/prediction.json`` (the
project's interchange format: the leader and the predicted follower) and
``<output>/prediction.blend``. ``--frames START:END`` (scene frames; the take's first pose
is frame 1) limits the prediction and both files to those frames.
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
    from topoformer_blender import operators, scene

    out = headless.check_output_folder(headless.output_path(args, args.output))
    prediction = headless.check_output_file(out / "prediction.json")
    blend = headless.check_output_file(out / "prediction.blend")
    headless.check_checkpoint(args)
    headless.load_scene(args)
    headless.apply_frames(args)
    headless.run_predict(args)
    headless.make_output_folder(out)
    # This run's outputs replace the last run's: removed before the first write, so a kill
    # or failure between the two writes leaves this run's .blend alone (or nothing), never
    # beside an earlier prediction.json. --no-blend keeps the earlier .blend (noted below).
    headless.remove_outputs(prediction, *(() if args.no_blend else (blend,)))
    if not args.no_blend:
        # The .blend first: should saving fail, no prediction.json pretends all went well.
        headless.save_blend(blend)
        print(f"blend: {blend}")
    leader = operators.leader_object(bpy.context)
    follower = scene.partner_of(leader)
    try:
        path = headless.write_scene_interaction(
            bpy.context, leader, follower, prediction
        )
    except (OSError, ValueError) as exc:
        raise SystemExit(f"cannot write {prediction}: {exc}") from None
    print(f"prediction: {path}")
    if args.no_blend and blend.is_file():
        print(f"note: {blend} is from an earlier run (--no-blend)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
