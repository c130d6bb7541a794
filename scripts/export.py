"""Export an interaction (optionally after predicting the follower) as one GLB.

    blender -b -P scripts/export.py -- --sample --predict --output out/interaction.glb
    python scripts/export.py --blend out/prediction.blend --output out/interaction.glb

Both people become animated armatures with limb meshes; the interpenetration flags animate
the limb colours (KHR_animation_pointer) and are stored in extras (see docs/addon.md). ``--frames
START:END`` exports (and with ``--predict`` predicts) only those scene frames.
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
        prog="export.py",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    headless.add_input_arguments(p)
    headless.add_predict_arguments(p)
    p.add_argument("--predict", action="store_true", help="predict the follower first")
    p.add_argument(
        "--output",
        default="out/interaction.glb",
        help="GLB to write (default: out/interaction.glb)",
    )
    p.add_argument(
        "--no-flags", action="store_true", help="no interpenetration colours"
    )
    return p


def main(argv=None) -> int:
    args = parser().parse_args(headless.script_argv(argv))
    headless.check_predict_options(args)
    import bpy
    from topoformer_blender import io_export

    try:
        # As the export operator names it (.glb added to a name without an extension).
        path = io_export.glb_path(headless.output_path(args, args.output))
    except ValueError as exc:
        raise SystemExit(f"--output: {exc}") from None
    if path.endswith(("/", "\\")):
        raise SystemExit(
            f"--output {args.output} names a folder; give a .glb file name"
        )
    out = headless.check_output_file(Path(path).resolve())
    if args.predict:
        headless.check_checkpoint(args)
    headless.load_scene(args)
    # One frame exports as a still pose (as the add-on's export); a prediction needs two.
    headless.apply_frames(args, one_frame=not args.predict, predicting=args.predict)
    if args.predict:
        headless.run_predict(args)
    # The core creates the GLB's folder when it writes: a failed export leaves nothing.
    try:
        result = bpy.ops.export_scene.topoformer_gltf(
            filepath=str(out), with_flags=not args.no_flags
        )
    except RuntimeError as exc:
        raise SystemExit(headless.report_text(exc)) from None
    headless.check_reports(result, "glTF export")
    print(f"glb: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
