# The dict shapes the module returns, as TypedDicts importable at run time
# (`from topoformer import Interaction`), so that annotations which name them work outside
# `if TYPE_CHECKING:` too. Executed once in the module's namespace at import (lib.rs,
# `add_typed_dicts`); the definitions must match `topoformer.pyi`
# (tests/python/test_robustness_module.py checks that each matches what the module returns).
# The functions return plain dicts: a TypedDict is a dict at run time.
from typing import NotRequired as _NotRequired
from typing import TypedDict as _TypedDict

import numpy as _np
import numpy.typing as _npt

_F32 = _npt.NDArray[_np.float32]
_Bool = _npt.NDArray[_np.bool_]


class Interaction(_TypedDict):
    layout: str
    fps: float
    action: str
    source: str
    leader: _F32
    follower: _F32
    notes: _NotRequired[list[str]]


class LayoutInfo(_TypedDict):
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


class PerFrame(_TypedDict):
    per_frame: _F32
    mean: float


class Flags(_TypedDict):
    mean: float
    threshold: float
    per_frame: _npt.NDArray[_np.uint32]
    flags: _Bool


class LimbFlags(_TypedDict):
    leader: _Bool
    follower: _Bool
    chain_names: list[str]


class RestArmature(_TypedDict):
    names: list[str]
    parents: list[int | None]
    heads: _F32
    tails: _F32
    rolls: _F32
    matrices: _F32
    directions: _F32
    lengths: _F32


class PoseBasis(_TypedDict):
    location: _F32
    rotation: _F32


class LocalTrs(_TypedDict):
    translation: _F32
    rotation: _F32


# This runs in the extension module `topoformer.topoformer`; users meet the classes in the
# package `topoformer` that re-exports it (as `Model` and `TopoformerError` declare).
for _cls in (
    Interaction, LayoutInfo, PerFrame, Flags, LimbFlags, RestArmature, PoseBasis, LocalTrs
):
    _cls.__module__ = "topoformer"

# Only the TypedDicts stay in the module: the helpers above are not part of the API.
del _TypedDict, _np, _npt, _F32, _Bool, _cls
