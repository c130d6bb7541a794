"""A small GLB reader for the tests (independent of the writer)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

_COMPONENTS = {5126: np.float32, 5123: np.uint16, 5121: np.uint8, 5125: np.uint32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_glb(path: Path) -> tuple[dict, bytes]:
    data = Path(path).read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON"
    doc = json.loads(data[20 : 20 + jlen])
    off = 20 + jlen
    blen, btype = struct.unpack_from("<I4s", data, off)
    assert btype == b"BIN\x00"
    return doc, data[off + 8 : off + 8 + blen]


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = _COMPONENTS[acc["componentType"]]
    width = _WIDTH[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride")
    item = np.dtype(dtype).itemsize * width
    if stride and stride != item:
        raise NotImplementedError("interleaved views")
    arr = np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=start)
    return arr.reshape(acc["count"], width)


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _local_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    scale = np.diag(np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64))
    m[:3, :3] = _quat_matrix(node.get("rotation", [0, 0, 0, 1])) @ scale
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


class Evaluator:
    """The scene of a GLB at its keyframes, as the glTF spec defines it (node TRS, parents,
    skinning), independent of how the writer structures it."""

    def __init__(self, path: Path):
        self.doc, self.binary = read_glb(path)
        doc = self.doc
        self.parent = {
            c: i for i, n in enumerate(doc["nodes"]) for c in n.get("children", [])
        }
        self.values: dict[tuple[int, str], np.ndarray] = {}
        self.times = np.zeros(1, dtype=np.float32)
        for anim in doc.get("animations", []):
            for ch in anim["channels"]:
                path_ = ch["target"]["path"]
                if path_ not in ("translation", "rotation", "scale"):
                    continue
                sampler = anim["samplers"][ch["sampler"]]
                self.times = accessor(doc, self.binary, sampler["input"])[:, 0]
                out = accessor(doc, self.binary, sampler["output"])
                self.values[(ch["target"]["node"], path_)] = out

    @property
    def frames(self) -> int:
        return len(self.times)

    def world(self, frame: int) -> list[np.ndarray]:
        """World matrix of every node at keyframe ``frame``."""
        nodes = self.doc["nodes"]
        out: list[np.ndarray | None] = [None] * len(nodes)

        def get(i: int) -> np.ndarray:
            if out[i] is None:
                node = dict(nodes[i])
                for key in ("translation", "rotation", "scale"):
                    if (i, key) in self.values:
                        node[key] = self.values[(i, key)][frame]
                m = _local_matrix(node)
                out[i] = get(self.parent[i]) @ m if i in self.parent else m
            return out[i]

        return [get(i) for i in range(len(nodes))]

    def mesh_vertices(self, frame: int) -> list[tuple[str, np.ndarray]]:
        """(node name, world vertex positions [V, 3]) of every primitive of every mesh
        node at keyframe ``frame`` (skinned meshes skinned, others by the node's matrix)."""
        doc, binary = self.doc, self.binary
        world = self.world(frame)
        result = []
        for i, node in enumerate(doc["nodes"]):
            if "mesh" not in node:
                continue
            for prim in doc["meshes"][node["mesh"]]["primitives"]:
                pos = accessor(doc, binary, prim["attributes"]["POSITION"]).astype(
                    float
                )
                pos4 = np.c_[pos, np.ones(len(pos))]
                if "skin" in node:
                    skin = doc["skins"][node["skin"]]
                    ibm = accessor(doc, binary, skin["inverseBindMatrices"])
                    ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)
                    mats = np.array(
                        [world[j] @ ibm[k] for k, j in enumerate(skin["joints"])]
                    )
                    joints = accessor(doc, binary, prim["attributes"]["JOINTS_0"])
                    weights = accessor(doc, binary, prim["attributes"]["WEIGHTS_0"])
                    v = np.zeros((len(pos), 4))
                    for k in range(4):
                        v += weights[:, k : k + 1] * np.einsum(
                            "vij,vj->vi", mats[joints[:, k]], pos4
                        )
                else:
                    v = pos4 @ world[i].T
                result.append((node.get("name", ""), v[:, :3]))
        return result


def gltf_to_z_up(p: np.ndarray) -> np.ndarray:
    """glTF's Y-up coordinates back to the project's Z-up ones: (x, y, z) → (x, −z, y)."""
    p = np.asarray(p)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def tube_errors(verts, pose, bones, radius: float) -> tuple[float, float]:
    """How far one person's limb surface is from round tubes of ``radius`` spanning its
    bones: (the worst distance of a vertex from the nearest bone's tube, the worst length
    of a bone its tube's vertices leave uncovered at either end), metres. ``verts`` ``[V, 3]``
    and ``pose`` ``[J, 3]`` in one frame (Z up); ``bones`` the layout's (parent, child)."""
    v = np.asarray(verts, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    bones = np.asarray(bones)
    a, b = pose[bones[:, 0]], pose[bones[:, 1]]  # [B, 3]
    length = np.linalg.norm(b - a, axis=1)
    unit = (b - a) / length[:, None]
    rel = v[:, None, :] - a[None]  # [V, B, 3]
    along = np.einsum("vbk,bk->vb", rel, unit)
    radial = np.linalg.norm(rel - along[..., None] * unit[None], axis=2)
    beyond = np.maximum(0.0, np.maximum(-along, along - length[None]))
    err = np.hypot(radial - radius, beyond)  # [V, B]
    gap = 0.0
    for k in range(len(bones)):
        # The vertices on this bone's tube cover it from joint to joint.
        ts = along[err[:, k] < 1e-4, k]
        gap = max(gap, max(ts.min(), length[k] - ts.max()) if len(ts) else length[k])
    return float(err.min(axis=1).max()), float(gap)
