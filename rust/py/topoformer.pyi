"""TopoFormer: reactive two-person motion prediction, Gauss linking integrals, rig and glTF.

The Rust core behind the Blender add-on. Conventions:

- A *motion* is a numpy array ``[T, J, 3]`` (converted to float32), metres, right-handed,
  Z up (Blender's frame), in the joint order of its layout. Coordinates must be finite and
  within ±1e6 m (:class:`TopoformerError` naming the array, frame and joint otherwise).
- An *interaction* is a dict ``{"layout": str, "fps": float, "action": str, "source": str,
  "leader": ndarray[T, J, 3] float32, "follower": ndarray[T, J, 3] float32}``.
- A *layout* is named ``"expi"``, ``"chi3d"`` or ``"kinect15"`` (``"sbu"``, ``"kinect"``
  are accepted for Kinect-15).
- Pair flags are ``[T-1, 6, 6]`` bool: row ``t`` is the transition from frame ``t`` to
  ``t+1``, ``[t, i, j]`` chain ``i`` of the first person (leader) against chain ``j`` of the
  second (follower), chains in ``CHAIN_NAMES`` order.

Errors: ``OSError`` when a file cannot be read or written; :class:`TopoformerError` (a
``ValueError``) for bad content, shapes, values or arguments, with the same message as the
``topoformer`` CLI. The GIL is released during heavy work.

The TypedDicts below (``Interaction``, ``LayoutInfo``, ...) exist at run time too
(``from topoformer import Interaction`` works); the functions return plain dicts of these
shapes.
"""

from collections.abc import Callable, Sequence
from os import PathLike
from typing import Any, Literal, NotRequired, TypedDict, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "TopoformerError",
    "BvhHeightError",
    "CHAINS",
    "CHAIN_NAMES",
    "DEFAULT_AIF_THRESHOLD",
    "PREDICTED_SOURCE",
    "CHAIN_COLORS",
    "FLAG_COLOR",
    "LIMB_RADIUS",
    "BVH_UNITS",
    "layouts",
    "layout",
    "read",
    "detect_format",
    "dataset_take_id",
    "read_bvh_pair",
    "match_joint_names",
    "write_interaction",
    "write_bvh",
    "convert",
    "synthetic_sample",
    "gli",
    "intra_gli",
    "cross_gli",
    "srrpe",
    "ame",
    "jme",
    "aif",
    "interpenetration_flags",
    "limb_flags",
    "bone_lengths",
    "with_bone_lengths",
    "floor_height",
    "on_floor_of",
    "rest_armature",
    "pose_basis",
    "local_trs",
    "export_gltf",
    "default_checkpoint",
    "has_model",
    "Model",
    "Interaction",
    "LayoutInfo",
    "PerFrame",
    "Flags",
    "LimbFlags",
    "RestArmature",
    "PoseBasis",
    "LocalTrs",
]

__version__: str
#: Number of chains per person (6).
CHAINS: int
#: ``["torso", "pelvis", "left_arm", "right_arm", "left_leg", "right_leg"]``.
CHAIN_NAMES: list[str]
#: GLI jump above which a chain pair counts as interpenetrating (0.5).
DEFAULT_AIF_THRESHOLD: float
#: How the ``source`` of an interaction whose follower TopoFormer predicted begins
#: (``"predicted by TopoFormer"``): `train` and `eval` note such takes in a takes folder.
PREDICTED_SOURCE: str
#: The product's one palette: ``{"leader": [...], "follower": [...]}``, the own colour
#: (linear RGBA) of each chain in ``CHAIN_NAMES`` order — the GLB's materials and the
#: Blender add-on's.
CHAIN_COLORS: dict[str, list[tuple[float, float, float, float]]]
#: Colour of a flagged (interpenetrating) limb, linear RGBA (red).
FLAG_COLOR: tuple[float, float, float, float]
#: Radius of the limb cylinders in metres (the GLB's default and the add-on's limbs).
LIMB_RADIUS: float
#: The common BVH length units: (metres per file unit, name, which files use it), the
#: default (centimetres) first; ``read(..., unit_to_metres=)`` takes the first field.
BVH_UNITS: tuple[tuple[float, str, str], ...]

_Path = str | PathLike[str]
_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
_Bool = npt.NDArray[np.bool_]

class TopoformerError(ValueError):
    """Invalid input or data (bad file content, shapes, values or arguments)."""

class BvhHeightError(TopoformerError):
    """A BVH person whose standing height, as read, is not a person's: a unit or up-axis
    mistake (``read``, ``read_bvh_pair``, ``read_people`` with ``check_height`` on)."""

    #: The up axis that gives a person's height: ``"x"``, ``"y"`` or ``"z"``.
    up: str
    #: The metres per file unit that does, or None when no common unit does.
    unit_to_metres: float | None
    #: The message without this module's keywords (for a front end naming its settings).
    reason: str

class Interaction(TypedDict):
    layout: str
    fps: float
    action: str
    source: str
    leader: _F32
    follower: _F32
    #: How the file was read where it does not say (an SBU take outside its dataset
    #: folder: the leader guessed); what the module returns always has it.
    notes: NotRequired[list[str]]

class LayoutInfo(TypedDict):
    name: str
    title: str
    joints: list[str]
    bones: list[tuple[int, int]]
    limb_chains: list[int]
    parents: list[int | None]
    chains: list[list[int]]
    chain_names: list[str]
    mirror: list[int]
    root: int
    fps: float
    intra_pairs: list[tuple[int, int]]

class PerFrame(TypedDict):
    per_frame: _F32
    mean: float

class Flags(TypedDict):
    mean: float
    threshold: float
    per_frame: npt.NDArray[np.uint32]
    flags: _Bool

class LimbFlags(TypedDict):
    leader: _Bool
    follower: _Bool
    chain_names: list[str]

class RestArmature(TypedDict):
    names: list[str]
    parents: list[int | None]
    heads: _F32
    tails: _F32
    rolls: _F32
    matrices: _F32
    directions: _F32
    lengths: _F32

class PoseBasis(TypedDict):
    location: _F32
    rotation: _F32

class LocalTrs(TypedDict):
    translation: _F32
    rotation: _F32

def layouts() -> list[str]:
    """Names of the built-in layouts: ``["expi", "chi3d", "kinect15"]``."""

def layout(name: str) -> LayoutInfo:
    """A layout: ``name`` (id), ``title``, ``joints``, ``bones`` ``(parent, child)``,
    ``parents`` (None for the root), ``chains`` (joint polylines), ``chain_names``,
    ``mirror``, ``root``, ``fps`` (native frame rate), ``intra_pairs`` (the 15 column pairs).
    """

def read(
    path: _Path,
    format: str | None = None,
    *,
    unit_to_metres: float | None = None,
    up: str | None = None,
    check_height: bool | None = None,
) -> Interaction:
    """Read an interaction file: ExPI ``.tsv``, CHI3D ``.json``, SBU ``skeleton_pos.txt``,
    a two-skeleton BVH or the interchange ``.json``. ``format`` (``expi``, ``chi3d``, ``sbu``,
    ``bvh``, ``interchange``) or None to detect it.

    For BVH input, as in :func:`read_bvh_pair`: ``unit_to_metres`` (None: 0.01, centimetres;
    1.0 for Blender's own BVH exporter, 0.0254 inches, 0.056444 CMU), ``up`` (None: ``"y"``;
    ``"z"`` for Blender's exporter) and ``check_height`` (None: True). Given for another
    format they raise :class:`TopoformerError`. ``notes`` says how the people were cast
    where the file does not say: an SBU take outside its dataset folder (no
    ``annotations.csv`` above it) gets the farther-travelling person as its leader; and
    when a person stands taller than 3 m, that the coordinates are not metres (with the
    unit that fits, e.g. millimetres)."""

def detect_format(path: _Path) -> str:
    """The format of one motion file as :func:`read` detects it: ``"expi"``, ``"chi3d"``,
    ``"sbu"``, ``"bvh"`` or ``"interchange"`` — from the name (``.tsv``, ``.bvh``,
    ``skeleton_pos.txt``), a JSON file's top-level keys, or else the content (a
    ``HIERARCHY`` header is BVH whatever the file is called). Raises :class:`OSError` for a
    missing or unreadable file and :class:`TopoformerError` for a folder or a file of no
    known format, naming the file."""

def dataset_take_id(path: _Path) -> str | None:
    """The id ``"<dataset>/<sequence id>"`` of a dataset file from its path alone (no file
    is read): ``"sbu/s01s02/05/001"`` for ``…/s01s02/05/001/skeleton_pos.txt``,
    ``"expi/acro1/a-frame1"``, ``"chi3d/s02/Hug 1"``; ``None`` for a path without its
    dataset's folder structure."""

def read_bvh_pair(
    leader: _Path,
    follower: _Path,
    layout: str = "kinect15",
    unit_to_metres: float = 0.01,
    up: str = "y",
    *,
    check_height: bool = True,
) -> Interaction:
    """Read two one-person BVH files of one capture (joints mapped to ``layout`` by name).

    ``unit_to_metres``: metres per file unit; ``up``: the file's up axis (``"y"``, ``"z"``).
    ``check_height``: refuse a person whose standing height (median head to lowest joint) is
    outside 0.8–2.6 m, naming the unit and up axis that would fit (a unit or axis mistake).
    """

def match_joint_names(layout: str, names: list[str]) -> list[str | None]:
    """For each joint of ``layout`` (in ``layout(name)["joints"]`` order), the name in
    ``names`` that the BVH reader would map to it, or None: the core's joint-name table and
    normalisation (namespace prefixes such as ``mixamorig:`` dropped, case and separators
    ignored; CMU's ``LeftShoulder`` clavicle is not taken for the shoulder when ``LeftArm``
    is there). Only ``kinect15`` has a table; other layouts raise :class:`TopoformerError`.
    """

def convert(
    interaction: Interaction, layout: str | None = None, fps: float | None = None
) -> Interaction:
    """The interaction in another layout (``"kinect15"`` from ExPI or CHI3D: retargeted,
    docs/formats.md "Retargeting") and/or frame rate (resampled; ``fps`` at most 10000).
    :class:`TopoformerError` for a resampling that would leave fewer than 2 frames of 2 or
    more, or make more than 100 times the frames or over 10 million frame-joints."""

def write_interaction(path: _Path, interaction: Interaction) -> None:
    """Write an interaction in the interchange format (atomic: temp file, then rename;
    missing parent folders are created)."""

def write_bvh(
    path: _Path,
    interaction: Interaction,
    person: Literal["leader", "follower"] = "follower",
    unit_to_metres: float = 0.01,
    up: str = "y",
) -> None:
    """Write one person of an interaction as a BVH file (atomic): the rig's skeleton under
    the layout's joint names, position and rotation channels on every joint, so that this
    module's ``read`` and Blender's BVH importer give the joints back exactly.
    ``unit_to_metres``/``up``: the file's convention (defaults: centimetres, Y up; Blender's
    own exporter writes ``1.0``, ``"z"``). docs/formats.md, "BVH output"."""

def synthetic_sample() -> Interaction:
    """The built-in procedural approach-and-handshake sample (Kinect-15; synthetic, not real
    data)."""

def gli(chain1: npt.ArrayLike, chain2: npt.ArrayLike) -> float:
    """Gauss linking integral of two polylines ``[N, 3]`` and ``[M, 3]``."""

def intra_gli(layout: str, motion: npt.ArrayLike) -> _F64:
    """The 15 intra-person chain-pair GLIs per frame, ``[T, 15]`` (``layout()["intra_pairs"]``
    column order)."""

def cross_gli(layout: str, a: npt.ArrayLike, b: npt.ArrayLike) -> _F64:
    """Cross-person GLI per frame, ``[T, 6, 6]``: ``[t, i, j]`` chain i of a vs chain j of b."""

def srrpe(layout: str, motion: npt.ArrayLike, buckets: bool = False) -> npt.NDArray[Any]:
    """srRPE per frame and intra-person chain pair ``[T, 15]``: minimum joint distances in
    metres (float32), or with ``buckets=True`` the integer buckets g(x) (int64)."""

def ame(pred: npt.ArrayLike, gt: npt.ArrayLike) -> PerFrame:
    """AME: per-frame MPJPE after the best rigid alignment (metres); ``{per_frame, mean}``."""

def jme(pred: npt.ArrayLike, gt: npt.ArrayLike) -> PerFrame:
    """JME: per-frame plain MPJPE (metres); ``{per_frame, mean}``."""

def aif(
    layout: str,
    pred_leader: npt.ArrayLike,
    pred_follower: npt.ArrayLike,
    gt_leader: npt.ArrayLike,
    gt_follower: npt.ArrayLike,
    threshold: float = 0.5,
) -> Flags:
    """AIF against ground truth: ``{mean, threshold, per_frame [T-1] (flagged pairs per
    transition), flags [T-1, 6, 6]}``. Needs T >= 2."""

def interpenetration_flags(
    layout: str, a: npt.ArrayLike, b: npt.ArrayLike, threshold: float = 0.5
) -> Flags:
    """Ground-truth-free flags (GLI jump > threshold): same dict as :func:`aif`."""

def limb_flags(layout: str, flags: npt.ArrayLike) -> LimbFlags:
    """Per-frame chain colouring flags from pair flags ``[T-1, 6, 6]``: ``{leader [T, 6],
    follower [T, 6], chain_names}``. Frame ``t+1`` of a chain is flagged when transition
    ``t -> t+1`` flags any pair containing it; frame 0 never is."""

def bone_lengths(layout: str, motion: npt.ArrayLike) -> _F32:
    """A body measured from a motion ``[T, J, 3]``: each bone's median length over the
    frames, ``[B]`` in the layout's bone order (``layout(name)["bones"]``), metres."""

def with_bone_lengths(
    layout: str, motion: npt.ArrayLike, lengths: npt.ArrayLike
) -> _F32:
    """``motion`` carried over to another body: every bone keeps its direction on every
    frame and gets ``lengths[b]`` (``[B]``, the layout's bone order); the root stays in place.
    Raises ``TopoformerError`` naming the bone for a length that is not positive or exceeds
    1e6 m."""

def floor_height(motion: npt.ArrayLike) -> float:
    """The floor under a motion ``[T, J, 3]``: the median over the frames of the height (z)
    of its lowest joint, metres."""

def on_floor_of(motion: npt.ArrayLike, reference: npt.ArrayLike) -> _F32:
    """``motion`` shifted vertically (one shift for every joint and frame) so that its
    :func:`floor_height` is ``reference``'s: e.g. a follower put on its leader's floor after
    :func:`with_bone_lengths` (which keeps the root, so moves the feet)."""

def rest_armature(layout: str, motion: npt.ArrayLike) -> RestArmature:
    """Rest armature of a motion (one bone per joint, head at the joint, pointing at its
    first child): ``names``, ``parents`` (None for the root), ``heads``/``tails`` ``[J, 3]``,
    ``rolls`` ``[J]`` (all 0), ``matrices`` ``[J, 4, 4]`` (row-major ``bone.matrix_local``
    Blender computes from head, tail, roll), ``directions``, ``lengths``. Build edit bones
    from heads, tails and rolls with ``use_connect = False``."""

def pose_basis(
    layout: str,
    motion: npt.ArrayLike,
    fps: float,
    rest_motion: npt.ArrayLike | None = None,
) -> PoseBasis:
    """Blender pose-bone basis per frame for the armature of ``rest_armature(layout,
    rest_motion or motion)``: ``location [T, J, 3]`` and ``rotation [T, J, 4]`` (w, x, y, z),
    to key as ``pose.bones[name].location`` / ``.rotation_quaternion``. Bone heads then
    reproduce the joints exactly. ``fps`` is the motion's frame rate: a twist taken on where
    a bone's swing flips unwinds in time (45° a second), not per frame."""

def local_trs(
    layout: str,
    motion: npt.ArrayLike,
    fps: float,
    rest_motion: npt.ArrayLike | None = None,
) -> LocalTrs:
    """glTF-style local node TRS per frame (what :func:`export_gltf` writes):
    ``translation [T, J, 3]``, ``rotation [T, J, 4]`` (x, y, z, w); ``fps`` as for
    :func:`pose_basis`."""

def export_gltf(
    path: _Path,
    interaction: Interaction,
    flags: npt.ArrayLike | None = None,
    aif: float | None = None,
    limb_radius: float = 0.045,
    frame_start: int | None = None,
    names: Sequence[str] | None = None,
) -> None:
    """Write one GLB: both people as armatures (``leader``, ``follower``, with skins — or
    ``names``, the leader's and the follower's name, e.g. their Blender objects': two
    different non-empty strings without control characters or surrounding white space,
    none a joint name of the layout, at most 255 bytes; they name each person's root node,
    skin, materials, meshes and limb nodes, and go to ``extras.topoformer.names``), limb
    cylinders (a node per bone under its parent joint, aimed and stretched to the child
    joint) with one material per chain and person (``CHAIN_COLORS``), the motion, and —
    with ``flags`` ``[T-1, 6, 6]`` — the limb colours animated through
    ``KHR_animation_pointer`` plus the flags (and ``aif``) in ``extras.topoformer``;
    ``frame_start`` (the scene frame of time 0) goes to the extras too. A ``.gltf`` name is
    refused (the file is binary: ``.glb``). Atomic write; missing parent folders are
    created."""

def default_checkpoint() -> str:
    """The default checkpoint: ``$TOPOFORMER_CHECKPOINT`` if set; else the first
    ``*.safetensors`` in ``checkpoints/`` inside the installed package; else, for a build from
    a source checkout, the first in that checkout's ``models/``. The path is absolute, with
    symbolic links and ``..`` resolved. ``OSError`` if none."""

def has_model() -> bool:
    """Whether this build includes the model (built with the cargo feature ``model``)."""

@final
class Model:
    """A trained TopoFormer checkpoint (only in builds with the ``model`` feature). Cannot
    be subclassed."""

    def __new__(cls, path: _Path) -> Model:
        """Load a checkpoint."""
    @property
    def layout(self) -> str:
        """The skeleton layout the model was trained on."""
    @property
    def labels(self) -> list[str]:
        """Interaction class labels, in the model's class order."""
    @property
    def fps(self) -> float:
        """The frame rate the model works at."""
    @property
    def path(self) -> str:
        """The checkpoint path: absolute, symbolic links and ``..`` resolved."""
    @property
    def decoding(self) -> str:
        """The checkpoint's default decoding: ``"autoregressive"`` or ``"parallel"``."""
    @property
    def networks(self) -> int:
        """How many networks the checkpoint holds: 1, or an ensemble's count (its
        prediction is the mean of theirs)."""
    def predict(
        self,
        leader: npt.ArrayLike,
        action: str,
        decoding: str | None = None,
        fps: float | None = None,
        floor_contact: bool = True,
        progress: Callable[[int, int], object] | None = None,
    ) -> _F32:
        """Predict the follower ``[T, J, 3]`` for a leader motion ``[T, J, 3]`` at
        :attr:`fps` and an action from :attr:`labels`; ``decoding`` is
        ``"autoregressive"`` or ``"parallel"`` (None: :attr:`decoding`); any other value
        raises :class:`TopoformerError` listing these. With ``fps`` the leader is at that
        rate instead: it is resampled to :attr:`fps`, predicted, and the follower resampled
        back, one pose per leader frame (the last frames, within one model frame of the
        end, hold the last predicted pose). With ``floor_contact`` (the default) the
        follower is shifted vertically so that its floor (:func:`floor_height`, the median
        over the frames of its lowest joint's height) is the leader's; ``False`` keeps the
        network's own height. ``progress(done, total)``, when given, is called after each
        predicted window (long takes are predicted in overlapping windows; an ensemble's
        networks count one each), without the GIL held between calls; an exception it
        raises stops the prediction and is raised by ``predict``."""
    def resamples(self, fps: float) -> bool:
        """Whether ``predict(..., fps=fps)`` resamples the leader to :attr:`fps`: when the two
        are not one rate by the core's rule (a rounded frame time's 15.0001 is the model's
        15; NTSC's 29.97 is not 30)."""
