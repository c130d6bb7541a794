"""Writers of small test files in the exact on-disk formats of each source.

The motions are procedural (two stick figures approaching each other and swinging their
arms), built in the canonical frame (metres, right-handed, Z up) and converted to each
format's native units and axes, so every reader's conversion path is exercised.  The tests
compare Blender against what ``topoformer.read`` returns for these files, never against
the numbers here.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

# The BVH writer shared with the other test folder's fixtures.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "common"))
from bvh_text import bvh_hierarchy

# Template poses: joint → (x, y, z) metres, facing +Y (the person's right is +X).
_BODY = {
    "head": (0.0, 0.0, 1.68),
    "nose": (0.0, 0.10, 1.58),
    "neck": (0.0, 0.0, 1.47),
    "thorax": (0.0, 0.0, 1.42),
    "spine": (0.0, 0.0, 1.20),
    "pelvis": (0.0, 0.0, 1.00),
    "lshoulder": (-0.18, 0.0, 1.44),
    "lelbow": (-0.22, 0.0, 1.15),
    "lwrist": (-0.24, 0.02, 0.90),
    "rshoulder": (0.18, 0.0, 1.44),
    "relbow": (0.22, 0.0, 1.15),
    "rwrist": (0.24, 0.02, 0.90),
    "lhip": (-0.10, 0.0, 0.95),
    "lknee": (-0.11, 0.02, 0.52),
    "lankle": (-0.11, 0.0, 0.09),
    "lheel": (-0.11, -0.04, 0.04),
    "ltoes": (-0.11, 0.14, 0.02),
    "rhip": (0.10, 0.0, 0.95),
    "rknee": (0.11, 0.02, 0.52),
    "rankle": (0.11, 0.0, 0.09),
    "rheel": (0.11, -0.04, 0.04),
    "rtoes": (0.11, 0.14, 0.02),
}
_BODY.update(
    {
        "fhead": (0.0, 0.09, 1.62),
        "lhead": (-0.08, 0.0, 1.64),
        "rhead": (0.08, 0.0, 1.64),
        "back": (0.0, -0.02, 1.45),
        "lwrist_a": (-0.25, 0.05, 0.86),
        "lwrist_b": (-0.23, -0.02, 0.86),
        "rwrist_a": (0.25, 0.05, 0.86),
        "rwrist_b": (0.23, -0.02, 0.86),
    }
)

KINECT15 = [
    ("HEAD", "head"),
    ("NECK", "neck"),
    ("TORSO", "spine"),
    ("LEFT_SHOULDER", "lshoulder"),
    ("LEFT_ELBOW", "lelbow"),
    ("LEFT_HAND", "lwrist"),
    ("RIGHT_SHOULDER", "rshoulder"),
    ("RIGHT_ELBOW", "relbow"),
    ("RIGHT_HAND", "rwrist"),
    ("LEFT_HIP", "lhip"),
    ("LEFT_KNEE", "lknee"),
    ("LEFT_FOOT", "lankle"),
    ("RIGHT_HIP", "rhip"),
    ("RIGHT_KNEE", "rknee"),
    ("RIGHT_FOOT", "rankle"),
]
EXPI = [
    "fhead", "lhead", "rhead", "back", "lshoulder", "rshoulder", "lelbow", "relbow",
    "lwrist", "rwrist", "lhip", "rhip", "lknee", "rknee", "lheel", "rheel", "ltoes", "rtoes",
]  # fmt: skip
# CHI3D joints3d_25: Human3.6M-17, then 2 points per foot (on ankles 3, 6), per wrist (13, 16).
CHI3D25 = [
    "pelvis", "rhip", "rknee", "rankle", "lhip", "lknee", "lankle", "spine", "thorax",
    "nose", "head", "lshoulder", "lelbow", "lwrist", "rshoulder", "relbow", "rwrist",
    "rheel", "rtoes", "lheel", "ltoes", "lwrist_a", "lwrist_b", "rwrist_a", "rwrist_b",
]  # fmt: skip


def motion(names: list[str], frames: int, person: int, gap: float = 1.6) -> np.ndarray:
    """``[T, J, 3]`` canonical motion of one person (0 faces +Y, 1 faces −Y), approaching."""
    base = np.array([_BODY[n] for n in names], dtype=np.float64)
    t = np.arange(frames)[:, None]
    out = np.repeat(base[None], frames, axis=0)
    arm = np.array([n[1:] in {"elbow", "wrist", "wrist_a", "wrist_b"} for n in names])
    swing = 0.12 * np.sin(0.3 * t + person)  # arms swing forward/back
    out[:, arm, 1] += swing
    out[:, arm, 2] += 0.05 * np.cos(0.3 * t + person)
    walk = np.linspace(0.0, 0.4, frames)[:, None]
    if person == 1:
        out[..., 0] *= -1.0
        out[..., 1] *= -1.0
        out[..., 1] += gap - walk
    else:
        out[..., 1] += walk
    return out


def write_expi(path: Path, frames: int = 40) -> Path:
    """ExPI mocap_cleaned.tsv: comma-separated, a header line, millimetres, Z up."""
    a = motion(EXPI, frames, 0) * 1000.0
    b = motion(EXPI, frames, 1) * 1000.0
    header = [f"{p}-{j}.{c}" for p in "mf" for j in EXPI for c in "xyz"]
    lines = [",".join(header)]
    for t in range(frames):
        lines.append(
            ",".join(f"{v:.3f}" for v in np.concatenate([a[t].ravel(), b[t].ravel()]))
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_chi3d(path: Path, frames: int = 40) -> Path:
    """CHI3D joints3d_25 JSON ``{"joints3d_25": [2, T, 25, 3]}`` in metres (here Y up)."""
    people = [motion(CHI3D25, frames, p) for p in (0, 1)]
    # Native frame Y up: canonical (x, y, z) = native (x, -z, y) → native = (x, z, -y).
    native = [np.stack([m[..., 0], m[..., 2], -m[..., 1]], axis=-1) for m in people]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps({"joints3d_25": np.round(np.stack(native), 5).tolist()}),
        encoding="utf-8",
    )
    return path


def write_sbu(path: Path, frames: int = 30) -> Path:
    """SBU skeleton_pos.txt: 91 comma-separated fields per line (frame, 2 × 15 × xyz)."""
    names = [n for _, n in KINECT15]
    lines = []
    people = []
    for p in (0, 1):
        m = motion(names, frames, p)
        m[..., 1] -= 3.0  # in front of the camera (depth = −y)
        m[..., 0] -= 0.0
        # canonical (X, −Z, Y)/1000 ← Kinect (X, Y, Z) mm ⇒ X = x, Y = z, Z = −y (metres).
        kx, ky, kz = m[..., 0] * 1000.0, m[..., 2] * 1000.0 - 800.0, -m[..., 1] * 1000.0
        people.append(
            np.stack(
                [(1280.0 - kx) / 2560.0, (960.0 - ky) / 1920.0, kz * 7.8125 / 10000.0],
                -1,
            )
        )
    for t in range(frames):
        vals = [str(t + 1)] + [f"{v:.6f}" for p in people for v in p[t].ravel()]
        lines.append(",".join(vals))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_interchange(path: Path, frames: int = 30, overlap: bool = False) -> Path:
    """The project's interchange JSON (docs/formats.md), Kinect-15 layout.

    ``overlap`` puts the two people almost on top of each other so limbs interpenetrate.
    """
    names = [n for _, n in KINECT15]
    gap = 0.15 if overlap else 1.6
    follower = motion(names, frames, 1, gap)
    if overlap:
        # Off the leader's exact mirror image: mirrored limbs crossed each other exactly,
        # and GLI jumps within 1e-15 of AIF's threshold were decided by rounding (the
        # add-on, reading Blender's f32 bones, and the file disagreed). Now the nearest
        # jump is 0.09 from the threshold.
        follower[..., 0] += 0.021
        follower[..., 2] += 0.013
    data = {
        "format": "topoformer-interaction",
        "version": 1,
        "layout": "kinect15",
        "fps": 15.0,
        "action": "05-shaking-hands",
        "source": "test fixture",
        "leader": np.round(motion(names, frames, 0, gap), 5).tolist(),
        "follower": np.round(follower, 5).tolist(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


# BVH skeleton: (name, parent, template joint); CMU/Mixamo-style names the core's Kinect-15
# name table knows.  "Hips" is an extra root joint (not a layout joint).
BVH_JOINTS = [
    ("Hips", None, "pelvis"),
    ("Spine", "Hips", "spine"),
    ("Neck", "Spine", "neck"),
    ("Head", "Neck", "head"),
    ("LeftArm", "Neck", "lshoulder"),
    ("LeftForeArm", "LeftArm", "lelbow"),
    ("LeftHand", "LeftForeArm", "lwrist"),
    ("RightArm", "Neck", "rshoulder"),
    ("RightForeArm", "RightArm", "relbow"),
    ("RightHand", "RightForeArm", "rwrist"),
    ("LeftUpLeg", "Hips", "lhip"),
    ("LeftLeg", "LeftUpLeg", "lknee"),
    ("LeftFoot", "LeftLeg", "lankle"),
    ("RightUpLeg", "Hips", "rhip"),
    ("RightLeg", "RightUpLeg", "rknee"),
    ("RightFoot", "RightLeg", "rankle"),
]
#: Kinect-15 joint → BVH joint of the fixture (what a user types in the mapping table).
BVH_MAPPING = {
    "HEAD": "Head",
    "NECK": "Neck",
    "TORSO": "Spine",
    "LEFT_SHOULDER": "LeftArm",
    "LEFT_ELBOW": "LeftForeArm",
    "LEFT_HAND": "LeftHand",
    "RIGHT_SHOULDER": "RightArm",
    "RIGHT_ELBOW": "RightForeArm",
    "RIGHT_HAND": "RightHand",
    "LEFT_HIP": "LeftUpLeg",
    "LEFT_KNEE": "LeftLeg",
    "LEFT_FOOT": "LeftFoot",
    "RIGHT_HIP": "RightUpLeg",
    "RIGHT_KNEE": "RightLeg",
    "RIGHT_FOOT": "RightFoot",
}


def write_bvh(path: Path, person: int, frames: int = 30, gap: float = 1.6) -> Path:
    """A one-person BVH (centimetres, Y up): the root translates, the arms and knees rotate."""

    def native(p):  # canonical Z-up metres → BVH Y-up centimetres
        x, y, z = p
        return np.array([x, z, -y]) * 100.0

    sign = -1.0 if person == 1 else 1.0
    # Person 1 is turned 180° about the up axis by its root rotation, not by its offsets.
    pos = {n: native(np.array(_BODY[t])) for n, _, t in BVH_JOINTS}
    bones = [
        (n, p, tuple(pos[n] - pos[p]) if p else (0.0, 0.0, 0.0))
        for n, p, _ in BVH_JOINTS
    ]
    hierarchy, order = bvh_hierarchy(
        bones,
        root_channels="6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        joint_channels="3 Zrotation Xrotation Yrotation",
        end_site="0.0000 5.0000 0.0000",
        offset_format="{:.4f}",
    )
    # The MOTION rows below are written in BVH_JOINTS order.
    assert order == list(range(len(BVH_JOINTS))), "BVH_JOINTS must be depth-first"
    lines = ["HIERARCHY", *hierarchy]
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0666667"]
    walk = np.linspace(0.0, 40.0, frames)
    for t in range(frames):
        root = pos["Hips"].copy()
        root[2] += -sign * walk[t] if person == 0 else walk[t]
        if person == 1:
            root[2] -= gap * 100.0
        vals = [root[0], root[1], root[2], 0.0, 0.0, 180.0 if person == 1 else 0.0]
        for name, parent, _ in BVH_JOINTS[1:]:
            angle = 0.0
            if name.endswith(("ForeArm", "Arm")):
                angle = 25.0 * np.sin(0.3 * t + person)
            elif name.endswith("Leg") and not name.endswith("UpLeg"):
                angle = 10.0 * np.sin(0.2 * t)
            vals += [0.0, angle, 0.0]
        lines.append(" ".join(f"{v:.4f}" for v in vals))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
