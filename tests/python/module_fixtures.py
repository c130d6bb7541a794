"""Writers of small files in each source's exact on-disk format, for reader tests."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

# The BVH writer shared with the other test folder's fixtures.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "common"))
from bvh_text import bvh_hierarchy

EXPI_JOINTS = [
    "fhead", "lhead", "rhead", "back", "lshoulder", "rshoulder", "lelbow", "relbow",
    "lwrist", "rwrist", "lhip", "rhip", "lknee", "rknee", "lheel", "rheel", "ltoes", "rtoes",
]  # fmt: skip


def write_expi(path: Path, frames: int = 6) -> Path:
    """ExPI ``mocap_cleaned.tsv``: comma-separated, header, millimetres, Z up."""
    header = [f"{p}-{j}.{c}" for p in "mf" for j in EXPI_JOINTS for c in "xyz"]
    rows = [",".join(header)]
    for t in range(frames):
        vals = [
            1000.0 * p + 10.0 * j + c + 0.25 * t - 3.5
            for p in range(2)
            for j in range(18)
            for c in range(3)
        ]
        rows.append(",".join(f"{v}" for v in vals))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(rows) + "\n")
    return path


def write_sbu(path: Path, frames: int = 8) -> Path:
    """SBU ``skeleton_pos.txt``: frame number then 2 x 15 x 3 normalised values."""
    rng = np.random.default_rng(3)
    base = rng.uniform(0.3, 0.7, size=(2, 15, 3))
    lines = []
    for t in range(frames):
        # Person 1 walks (travels farther, so it is the leader without annotations).
        pose = base.copy()
        pose[0, :, 0] += 0.01 * t
        pose[1, :, 0] += 0.001 * t
        vals = [f"{t + 1}"] + [f"{v:.6f}" for v in pose.reshape(-1)]
        lines.append(",".join(vals))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _chi3d_pose(t: int) -> np.ndarray:
    w = 0.01 * t
    p = np.zeros((25, 3))
    pts = {
        0: (0.0, 0.0, 0.95), 1: (0.0, -0.10, 0.93), 2: (0.02, -0.11, 0.50),
        3: (0.0, -0.11, 0.08), 4: (0.0, 0.10, 0.93), 5: (0.02 + w, 0.11, 0.50),
        6: (0.0, 0.11, 0.08), 7: (0.0, 0.0, 1.20), 8: (0.0, 0.0, 1.45),
        9: (0.10, 0.0, 1.58), 10: (0.0, 0.0, 1.70), 11: (0.0, 0.18, 1.42),
        12: (0.0, 0.22, 1.15), 13: (0.05 + w, 0.24, 0.90), 14: (0.0, -0.18, 1.42),
        15: (0.0, -0.22, 1.15), 16: (0.05, -0.24, 0.90), 17: (0.17, -0.11, 0.02),
        18: (-0.06, -0.11, 0.02), 19: (0.17, 0.11, 0.02), 20: (-0.06, 0.11, 0.02),
        21: (0.08, 0.25, 0.82), 22: (0.04, 0.27, 0.82), 23: (0.08, -0.25, 0.82),
        24: (0.04, -0.27, 0.82),
    }  # fmt: skip
    for j, v in pts.items():
        p[j] = v
    return p


def write_chi3d(path: Path, frames: int = 5) -> Path:
    """CHI3D ``joints3d_25/<Action N>.json``: ``[2, T, 25, 3]`` metres, Z up."""
    import json

    persons = []
    for x0, turn in ((-0.5, False), (0.5, True)):
        seq = []
        for t in range(frames):
            q = _chi3d_pose(t)
            if turn:
                q = q * np.array([-1.0, -1.0, 1.0])
            q = q + np.array([x0, 0.0, 0.0])
            seq.append(q.tolist())
        persons.append(seq)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"joints3d_25": persons}))
    return path


# Kinect-15 hierarchy for BVH: (name, parent, offset in cm, Y up).
_BVH_BONES = [
    ("TORSO", None, (0.0, 0.0, 0.0)),
    ("NECK", "TORSO", (0.0, 30.0, 0.0)),
    ("HEAD", "NECK", (0.0, 20.0, 0.0)),
    ("LEFT_SHOULDER", "NECK", (18.0, 0.0, 0.0)),
    ("LEFT_ELBOW", "LEFT_SHOULDER", (0.0, -28.0, 0.0)),
    ("LEFT_HAND", "LEFT_ELBOW", (0.0, -25.0, 0.0)),
    ("RIGHT_SHOULDER", "NECK", (-18.0, 0.0, 0.0)),
    ("RIGHT_ELBOW", "RIGHT_SHOULDER", (0.0, -28.0, 0.0)),
    ("RIGHT_HAND", "RIGHT_ELBOW", (0.0, -25.0, 0.0)),
    ("LEFT_HIP", "TORSO", (10.0, -20.0, 0.0)),
    ("LEFT_KNEE", "LEFT_HIP", (0.0, -42.0, 0.0)),
    ("LEFT_FOOT", "LEFT_KNEE", (0.0, -40.0, 0.0)),
    ("RIGHT_HIP", "TORSO", (-10.0, -20.0, 0.0)),
    ("RIGHT_KNEE", "RIGHT_HIP", (0.0, -42.0, 0.0)),
    ("RIGHT_FOOT", "RIGHT_KNEE", (0.0, -40.0, 0.0)),
]


def write_bvh(path: Path, frames: int = 6, x0: float = 0.0, phase: float = 0.0) -> Path:
    """A one-person BVH (centimetres, Y up) with Kinect-15 joint names."""
    hierarchy, order = bvh_hierarchy(
        _BVH_BONES,
        root_channels="6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        joint_channels="3 Zrotation Xrotation Yrotation",
        end_site="0.0 5.0 0.0",
    )
    lines = ["HIERARCHY", *hierarchy]
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    for t in range(frames):
        vals: list[float] = []
        for i in order:
            if _BVH_BONES[i][1] is None:
                vals += [x0 + 2.0 * t, 100.0, 0.0, 0.0, 0.0, 0.0]
            else:
                vals += [
                    10.0 * np.sin(0.3 * t + i + phase),
                    5.0 * np.cos(0.2 * t + i),
                    0.0,
                ]
        lines.append(" ".join(f"{v:.5f}" for v in vals))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path
