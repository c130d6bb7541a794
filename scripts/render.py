"""Render an interaction headlessly: PNG frames, an MP4 and a contact sheet of key frames.

    blender -b -P scripts/render.py -- --sample --predict --output out/render
    python scripts/render.py --blend out/prediction.blend --output out/render --samples 16

Cycles on the CPU by default (works without a GPU or a display); ``--engine`` picks
Workbench or EEVEE where an EGL/GL context exists.  Limbs show the interpenetration
colours (red on flagged frames) unless ``--no-flags``.  The contact sheet is composed inside
Blender from the rendered PNGs' pixel buffers (numpy), no imaging library needed.
Writes ``<output>/frames/frame_####.png``, ``<output>/interaction.mp4`` and
``<output>/contact_sheet.png`` (an earlier run's frames, video and sheet there are removed
first). ``--frames START:END`` renders (and with ``--predict`` predicts) only those scene
frames.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

from topoformer_blender import headless


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="render.py",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    headless.add_input_arguments(p)
    headless.add_predict_arguments(p)
    p.add_argument("--predict", action="store_true", help="predict the follower first")
    p.add_argument(
        "--output", default="out/render", help="output folder (default: out/render)"
    )
    p.add_argument(
        "--engine",
        default="CYCLES",
        choices=["CYCLES", "WORKBENCH", "EEVEE"],
        help="render engine (default: Cycles on the CPU)",
    )
    p.add_argument("--samples", type=int, default=8, help="Cycles samples (default 8)")
    p.add_argument(
        "--resolution", default="320x240", help="WIDTHxHEIGHT (default 320x240)"
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=24,
        help="render at most this many frames, evenly spaced (default 24; 0 = all)",
    )
    p.add_argument(
        "--sheet",
        type=int,
        default=8,
        help="key frames on the contact sheet (default 8)",
    )
    p.add_argument(
        "--sheet-columns",
        type=int,
        default=4,
        help="columns of the contact sheet (default 4)",
    )
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument(
        "--no-flags", action="store_true", help="no interpenetration colours"
    )
    return p


def setup_stage(bpy, context, people):
    """Floor, sun, world colour and a camera that frames every joint of the clip, looking
    across the line between the two people (a side view of the interaction)."""
    from mathutils import Euler, Vector

    coords = np.concatenate([m.reshape(-1, 3) for m in people])
    sc = context.scene
    world = sc.world or bpy.data.worlds.new("World")
    sc.world = world
    world.color = (0.8, 0.8, 0.82)
    if world.node_tree is not None:
        for node in world.node_tree.nodes:
            if node.type == "BACKGROUND":
                node.inputs[0].default_value = (0.85, 0.86, 0.9, 1.0)
                node.inputs[1].default_value = 0.7
    floor_z = float(coords[:, 2].min())
    mesh = bpy.data.meshes.new("Floor")
    half = 20.0
    verts = [(-half, -half, floor_z), (half, -half, floor_z), (half, half, floor_z)]
    verts.append((-half, half, floor_z))
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    floor = bpy.data.objects.new("Floor", mesh)
    mat = bpy.data.materials.new("Floor")
    mat.diffuse_color = (0.5, 0.5, 0.5, 1.0)
    mesh.materials.append(mat)
    sc.collection.objects.link(floor)
    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = 3.5
    sun = bpy.data.objects.new("Sun", sun_data)
    sun.rotation_euler = Euler((math.radians(35), math.radians(15), math.radians(40)))
    sc.collection.objects.link(sun)
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 40
    cam = bpy.data.objects.new("Camera", cam_data)
    sc.collection.objects.link(cam)
    sc.camera = cam
    # Horizontal direction from one person's mean position to the other's.
    centres = [Vector(m.reshape(-1, 3).mean(0).tolist()) for m in people]
    across = (centres[-1] - centres[0]) if len(centres) > 1 else Vector((1.0, 0.0, 0.0))
    across.z = 0.0
    if across.length < 1e-6:
        across = Vector((1.0, 0.0, 0.0))
    view = Vector((-across.y, across.x, 0.0)).normalized()  # perpendicular, horizontal
    view.z = -math.tan(math.radians(15))  # looking slightly down
    cam.rotation_euler = view.to_track_quat("-Z", "Y").to_euler()
    context.view_layer.update()
    depsgraph = context.evaluated_depsgraph_get()
    location, _scale = cam.camera_fit_coords(
        depsgraph, [float(v) for v in coords.ravel()]
    )
    cam.location = location
    # Step back 15 % so limbs are not cut at the border.
    back = cam.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))
    distance = (cam.location - Vector(coords.mean(0).tolist())).length
    cam.location = cam.location + back * (0.15 * distance)
    return cam


def key_frames(frames, flagged, count):
    """Up to ``count`` rendered frames for the sheet: evenly spaced, with up to half of them
    replaced by the first frame of each run of flagged frames, in frame order."""
    count = max(1, min(count, len(frames)))
    even = [
        frames[round(i * (len(frames) - 1) / max(1, count - 1))] for i in range(count)
    ]
    rendered_flagged = [f for f in frames if f in flagged]
    starts = [
        f
        for i, f in enumerate(rendered_flagged)
        if i == 0 or rendered_flagged[i - 1] != frames[frames.index(f) - 1]
    ]
    chosen = starts[: count // 2] if count > 1 else starts[:1]
    rest = [f for f in even if f not in chosen]
    # Keep the evenly spaced frames farthest from a chosen flagged frame.
    rest.sort(key=lambda f: -min((abs(f - c) for c in chosen), default=0))
    return sorted(chosen + rest[: count - len(chosen)])


def compose_sheet(bpy, pngs, columns, path):
    """Tile PNG renders into one image with numpy on Blender's pixel buffers."""
    tiles = []
    for png in pngs:
        img = bpy.data.images.load(str(png))
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
        tiles.append(px.reshape(h, w, 4))
        bpy.data.images.remove(img)
    h, w = tiles[0].shape[:2]
    cols = max(1, min(columns, len(tiles)))
    rows = math.ceil(len(tiles) / cols)
    gap = 4
    sheet_h, sheet_w = rows * h + (rows + 1) * gap, cols * w + (cols + 1) * gap
    sheet = np.ones((sheet_h, sheet_w, 4), dtype=np.float32)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        # Blender's pixel rows run bottom to top: row 0 of the sheet is its bottom.
        y0 = sheet_h - (r + 1) * (h + gap)
        x0 = gap + c * (w + gap)
        sheet[y0 : y0 + h, x0 : x0 + w] = tile
    out = bpy.data.images.new("contact_sheet", sheet_w, sheet_h, alpha=True)
    out.pixels.foreach_set(sheet.ravel())
    out.file_format = "PNG"
    with headless.replacing(path) as tmp:
        out.filepath_raw = str(tmp)
        out.save()
    bpy.data.images.remove(out)
    return path


def render_frames(start: int, end: int, most: int) -> list[int]:
    """The scene frames to render: every frame of ``start``–``end``, or with ``most`` > 0
    at most that many, evenly spaced from the first frame to the last (the contact sheet
    then can show the final pose)."""
    total = end - start + 1
    if most <= 0 or most >= total:
        return list(range(start, end + 1))
    if most == 1:
        return [start]
    return sorted({round(x) for x in np.linspace(start, end, most)})


def encode_video(bpy, pngs, fps, path, compat):
    """MP4 from the PNG sequence with the sequencer of a scratch scene."""
    import os

    sc = bpy.data.scenes.new("video")
    first = bpy.data.images.load(str(pngs[0]))
    sc.render.resolution_x, sc.render.resolution_y = first.size
    bpy.data.images.remove(first)
    sc.render.resolution_percentage = 100
    sc.render.fps = max(1, round(fps))
    sc.render.fps_base = sc.render.fps / fps
    if not compat.ffmpeg_mp4(sc):
        bpy.data.scenes.remove(sc)
        return None
    ed = sc.sequence_editor_create()
    strips = compat.sequencer_strips(ed)
    strip = strips.new_image("frames", str(pngs[0]), channel=1, frame_start=1)
    for png in pngs[1:]:
        strip.elements.append(os.path.basename(png))
    sc.frame_start = 1
    sc.frame_end = len(pngs)
    sc.render.use_sequencer = True
    try:
        # The temporary name ends in .mp4 too: Blender then writes it as it is (to a name
        # without the extension it would add the frame range and ".mp4").
        with headless.replacing(path) as tmp:
            sc.render.filepath = str(tmp)
            with bpy.context.temp_override(scene=sc):
                bpy.ops.render.render(animation=True, scene=sc.name)
            if not tmp.is_file():
                raise SystemExit(f"the video encoder wrote no {path}")
    finally:
        bpy.data.scenes.remove(sc)
    return path


def main(argv=None) -> int:
    args = parser().parse_args(headless.script_argv(argv))
    headless.check_predict_options(args)
    import bpy
    from topoformer_blender import compat, operators, scene

    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        raise SystemExit(
            f"--resolution must be WIDTHxHEIGHT, got '{args.resolution}'"
        ) from None
    # Blender would clamp these silently (4 × 10 pixels, 1 sample; its RNA maxima above):
    # say so instead.
    if width < 16 or height < 16:
        raise SystemExit(
            f"--resolution must be at least 16x16, got '{args.resolution}'"
        )
    most_x, most_y = (
        bpy.types.RenderSettings.bl_rna.properties[f"resolution_{axis}"].hard_max
        for axis in "xy"
    )
    if width > most_x or height > most_y:
        raise SystemExit(
            f"--resolution must be at most {most_x}x{most_y}, got '{args.resolution}'"
        )
    for option, value, least in (
        ("--samples", args.samples, 1),
        ("--max-frames", args.max_frames, 0),
        ("--sheet", args.sheet, 1),
        ("--sheet-columns", args.sheet_columns, 1),
    ):
        if value < least:
            raise SystemExit(f"{option} must be at least {least}, got {value}")
    # The Cycles add-on (enabled in every bpy build) defines scene.cycles; its settings
    # type is not in bpy.types, so it is read through the scene's property.
    cycles = bpy.types.Scene.bl_rna.properties.get("cycles")
    if cycles is not None:
        most = cycles.fixed_type.properties["samples"].hard_max
        if args.samples > most:
            raise SystemExit(f"--samples must be at most {most}, got {args.samples}")
    out = headless.check_output_folder(headless.output_path(args, args.output))
    if args.predict:
        headless.check_checkpoint(args)
    headless.load_scene(args)
    headless.apply_frames(args, predicting=args.predict)
    if args.predict:
        headless.run_predict(args)
    context = bpy.context
    sc = context.scene
    leader = operators.leader_object(context)
    follower = scene.partner_of(leader)
    people = [leader] + ([follower] if follower is not None else [])
    if not args.no_flags and follower is not None:
        try:
            result = bpy.ops.topoformer.show_interpenetrations()
        except RuntimeError as exc:
            raise SystemExit(headless.report_text(exc)) from None
        # Blender has printed the operator's report (the status) on stdout already.
        headless.check_reports(result, "Show interpenetrations")
    start, end = operators.frame_range(context)
    frames = render_frames(start, end, args.max_frames)
    setup_stage(bpy, context, scene.sample_joints(context, people, frames))
    headless.make_output_folder(out / "frames")
    # An earlier run's outputs would mix with this run's (its frames beyond this run's, its
    # sheet and video beside new frames after a kill): all go before the first render.
    sheet_path, video_path = out / "contact_sheet.png", out / "interaction.mp4"
    earlier_video = video_path.is_file()
    headless.remove_outputs(
        *sorted((out / "frames").glob("frame_*.png")), sheet_path, video_path
    )
    if args.no_video and earlier_video:
        print(f"note: removed {video_path} of an earlier run (--no-video)")
    if args.engine == "CYCLES":
        compat.cycles_cpu(sc, args.samples)
    elif args.engine == "EEVEE":
        engines = {
            i.identifier for i in sc.render.bl_rna.properties["engine"].enum_items
        }
        sc.render.engine = (
            "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in engines else "BLENDER_EEVEE"
        )
    else:
        sc.render.engine = "BLENDER_WORKBENCH"
        sc.display.shading.color_type = "MATERIAL"
    sc.render.resolution_x, sc.render.resolution_y = width, height
    sc.render.resolution_percentage = 100
    compat.png_output(sc)
    pngs = [out / "frames" / f"frame_{f:04d}.png" for f in frames]
    # Frame by frame: the frames chosen are evenly spaced over the whole range, its last
    # frame included, which an animation render's one frame step cannot give.
    started = time.monotonic()
    for k, (f, png) in enumerate(zip(frames, pngs, strict=True), start=1):
        sc.frame_set(f)
        sc.render.filepath = str(png)
        bpy.ops.render.render(write_still=True)
        elapsed = time.monotonic() - started
        left = elapsed / k * (len(pngs) - k)
        print(
            f"rendered frame {f} ({k}/{len(pngs)}, {elapsed:.1f} s, about {left:.0f} s "
            "left)",
            flush=True,
        )
        if k == 1 and args.engine == "EEVEE":
            # Known only once EEVEE has drawn: background mode has no GPU module before.
            # On a software rasteriser EEVEE takes tens of seconds a frame (Workbench,
            # also OpenGL, stays well under a second; docs/addon.md, "Headless scripts").
            software = compat.software_gl_renderer()
            if software:
                print(
                    f"note: EEVEE draws with OpenGL, here the software renderer "
                    f"{software} (no GPU): slow; Cycles on the CPU (the default) and "
                    "Workbench are much faster on such a machine",
                    flush=True,
                )
    missing = [p for p in pngs if not p.is_file()]
    if missing:
        raise SystemExit(f"render wrote no {missing[0]}")
    print(f"frames: {out / 'frames'} ({len(pngs)} PNG)")
    flagged = set()
    for obj in people:
        for mat in scene.person_materials(obj):
            keyed = scene.flagged_frames(mat)
            if keyed is not None:
                flagged.update(int(f) for f in keyed)
    picks = key_frames(frames, flagged, args.sheet)
    print(
        f"contact sheet frames: {picks} (flagged among rendered: {sorted(flagged & set(frames))})"
    )
    sheet = compose_sheet(
        bpy,
        [pngs[frames.index(f)] for f in picks],
        args.sheet_columns,
        sheet_path,
    )
    print(f"contact sheet: {sheet}")
    if not args.no_video:
        # The frames' mean spacing: the video lasts as long as the range it shows.
        step = (end - start) / (len(frames) - 1) if len(frames) > 1 else 1.0
        fps = sc.render.fps / sc.render.fps_base / step
        video = encode_video(bpy, pngs, fps, video_path, compat)
        print(
            f"video: {video}"
            if video
            else "video: skipped (this Blender has no FFmpeg)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
