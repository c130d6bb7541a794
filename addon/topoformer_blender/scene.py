"""Moving arrays between the ``topoformer`` module and Blender data-blocks.

Nothing here computes geometry: rest bones and pose bases come from
``topoformer.rest_armature`` / ``topoformer.pose_basis``, flags from the metric functions.
This file only creates armatures, limb meshes, materials and actions, keys them in bulk,
and reads evaluated bone heads back.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import re

import bmesh
import bpy
import numpy as np
from mathutils import Matrix

from . import compat
from .bridge import module

#: The roles of the two people (``object.topoformer.role``).
ROLES = ("LEADER", "FOLLOWER")


def chain_color(role: str, chain: int) -> tuple[float, float, float, float]:
    """Own colour (linear RGBA) of a chain: the core's one palette, which the GLB export
    uses too, so an exported file looks as the scene does.  Red is reserved for flags."""
    colors = module().CHAIN_COLORS[role.lower()]
    return tuple(colors[chain % len(colors)])


def flag_color() -> tuple[float, float, float, float]:
    return tuple(module().FLAG_COLOR)


def limb_radius() -> float:
    return float(module().LIMB_RADIUS)


FLAGS_ACTION_PREFIX = "TopoFormer flags"
#: Custom property marking the actions and armature data of a prediction.
PREDICTED_KEY = "topoformer_predicted"
#: Custom properties of a prediction's action, stored when it was keyed: its name then and
#: the fingerprint of its keys (``keys_fingerprint``). Predicting again replaces it only
#: while both still match; an edited or renamed one is the animator's work and is kept.
PREDICTED_NAME_KEY = "topoformer_predicted_name"
PREDICTED_KEYS_KEY = "topoformer_predicted_keys"


def keys_fingerprint(action: bpy.types.Action) -> str:
    """A digest of what an action plays: every F-curve's path and index, its keys'
    frames, values and interpolations, its modifiers' count and its mute switch.

    Exact float32 bytes: nothing but an edit changes a stored key (save and reload keep
    them bit for bit). Bezier handles are left out: the add-on keys LINEAR, where they
    do nothing and Blender may recompute them; an edit that makes them matter (another
    interpolation) changes the interpolations, which are in."""
    digest = hashlib.sha256()
    curves = sorted(
        compat.action_fcurves(action), key=lambda fc: (fc.data_path, fc.array_index)
    )
    for fcurve in curves:
        frames, values = compat.fcurve_values(fcurve)
        digest.update(f"{fcurve.data_path}[{fcurve.array_index}]".encode())
        digest.update(f"{len(frames)} {len(fcurve.modifiers)} {fcurve.mute}".encode())
        digest.update(frames.tobytes())
        digest.update(values.tobytes())
        digest.update(compat.keyframe_interpolations(fcurve).tobytes())
    return digest.hexdigest()


def mark_prediction(action: bpy.types.Action) -> None:
    """Remember a prediction's action as keyed (its name and keys' fingerprint)."""
    action[PREDICTED_KEY] = True
    action[PREDICTED_NAME_KEY] = action.name
    action[PREDICTED_KEYS_KEY] = keys_fingerprint(action)


def prediction_changes(action: bpy.types.Action) -> str:
    """How the animator changed an earlier prediction's action since it was keyed
    ("renamed", "edited", "renamed and edited"), or "" when it is untouched. One keyed
    before the add-on stored fingerprints ("untracked") cannot be told apart from an
    edited one: it is kept rather than lost."""
    stored_name = action.get(PREDICTED_NAME_KEY)
    stored_keys = action.get(PREDICTED_KEYS_KEY)
    if stored_name is None or stored_keys is None:
        return "untracked"
    changes = []
    # Blender's own numbering (".001": a Shift+D copy, an append) is not a rename.
    if not re.fullmatch(re.escape(stored_name) + r"(\.\d{3,})?", action.name):
        changes.append("renamed")
    if keys_fingerprint(action) != stored_keys:
        changes.append("edited")
    return " and ".join(changes)


# --------------------------------------------------------------------------- layouts
def layout_info(name: str) -> dict:
    return module().layout(name)


# --------------------------------------------------------------------------- materials
def new_materials(
    prefix: str, role: str, chain_names: list[str], chains=None
) -> dict[int, bpy.types.Material]:
    """NEW chain materials for a person, by chain number: every chain of ``chain_names``,
    or only those in ``chains``. Never looked up by name: a material called
    "Leader.torso" may be a renamed person's, or a deleted one's with its flag keys."""
    mats = {}
    wanted = range(len(chain_names)) if chains is None else chains
    for k in wanted:
        chain = chain_names[k]
        mat = bpy.data.materials.new(f"{prefix}.{chain}")
        compat.use_material_nodes(mat)
        color = chain_color(role, k)
        mat["topoformer_color"] = list(color)
        mat["topoformer_chain"] = k
        mat.diffuse_color = color
        socket = compat.principled_base_color_input(mat)
        if socket is not None:
            socket.default_value = color
        mats[k] = mat
    return mats


# --------------------------------------------------------------------------- armatures
def ensure_object_mode(context) -> None:
    """Leave Edit / Pose Mode: the add-on reads evaluated poses and rebuilds armature
    data, and both only see what Object Mode has written back."""
    obj = context.view_layer.objects.active
    if obj is not None and obj.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")


def is_built_person(obj: bpy.types.Object) -> bool:
    """An armature the add-on built (one bone per layout joint, named after it): the only
    kind Predict Reaction re-keys and rebuilds. An animator's own rig (a bone mapping, or
    no role) is never changed."""
    props = obj.topoformer
    return (
        obj.type == "ARMATURE"
        and bool(props.layout)
        and len(props.mapping) == 0
        and props.role in ROLES
    )


def partner_of(obj: bpy.types.Object) -> bpy.types.Object | None:
    """``obj``'s partner (leader ↔ follower), or None when there is none or it was deleted.

    Deleting an object (X ▸ Delete) unlinks it from every scene, but the partner pointer
    keeps it alive in the file: such a partner counts as gone.
    """
    partner = obj.topoformer.partner
    if partner is None or not partner.users_scene:
        return None
    return partner


def remove_deleted_partner(obj: bpy.types.Object) -> str:
    """Let go of a partner the user deleted (kept alive only by ``obj``'s pointer), with
    the limbs X ▸ Delete leaves behind and the data only it used. Returns its name, or ""
    when there was none."""
    partner = obj.topoformer.partner
    if partner is None or partner.users_scene:
        return ""
    name = partner.name
    obj.topoformer.partner = None
    if partner.users == 0:
        # Its data go too: left unused, they would push the new follower's names to
        # "Follower.001" and stay in the saved file.
        _remove_people([partner])
    else:
        for limb in limb_objects(partner):
            bpy.data.objects.remove(limb)
    return name


def purge_deleted_people() -> list[str]:
    """Remove the people (add-on roles) that were deleted but are kept in the file only by
    each other's partner pointers (or the panel's leader): X ▸ Delete on a whole pair
    leaves both alive, surviving save and reload, and every later import becomes
    "Leader.001". Their limbs and the data only they used go too. Returns their names."""
    gone = {
        o
        for o in bpy.data.objects
        if o.topoformer.role in ROLES and not o.users_scene and not o.use_fake_user
    }

    def referrers(obj):
        pointers = [p for p in gone if p.topoformer.partner == obj]
        panels = [sc for sc in bpy.data.scenes if sc.topoformer.leader == obj]
        return pointers, panels

    # Anyone still used elsewhere stays, and so do the people only it points at.
    changed = True
    while changed:
        changed = False
        for obj in list(gone):
            pointers, panels = referrers(obj)
            if obj.users != len(pointers) + len(panels):
                gone.discard(obj)
                changed = True
    names = sorted(o.name for o in gone)
    for obj in gone:
        for sc in referrers(obj)[1]:
            sc.topoformer.leader = None
    for obj in gone:
        obj.topoformer.partner = None
    if gone:
        _remove_people(gone)
    return names


def _remove_people(people) -> None:
    """Remove armatures the add-on built, with their limbs and the data only they used
    (limb meshes, armature data, chain materials and their flag keys, the action they
    play). Data another person or the animator still uses, or kept with a fake user,
    stays."""
    meshes, armatures, materials, actions = [], [], [], []
    for obj in people:
        for mat in person_materials(obj):
            if mat in materials:
                continue
            materials.append(mat)
            actions.extend(_flag_actions(mat))
        for limb in limb_objects(obj):
            if limb.data not in meshes:
                meshes.append(limb.data)
            bpy.data.objects.remove(limb)
        armatures.append(obj.data)
        target = compat.assigned_action(obj)
        if target is not None:
            actions.append(target.action)
        bpy.data.objects.remove(obj)
    # Meshes before materials: a material is free once its meshes are gone. Data that
    # another person (or the animator) still uses stays.
    for blocks, store in (
        (meshes, bpy.data.meshes),
        (armatures, bpy.data.armatures),
        (materials, bpy.data.materials),
        (actions, bpy.data.actions),
    ):
        # Each once: a block shared by two people is gone after its first removal.
        for block in dict.fromkeys(blocks):
            if block is not None and block.users == 0 and not block.use_fake_user:
                store.remove(block)
    # X ▸ Delete frees the limbs at once, so their meshes and materials were not reached
    # through the people; unused, they would take the new people's names.
    remove_freed_limb_data()


def remove_freed_limb_data() -> None:
    """Remove the limb meshes and chain materials nothing uses any more (X ▸ Delete on
    limbs frees the objects but leaves their data until the file is saved), with their
    flag keys: left, they would push the names of new ones to "Follower.left_arm.001"."""
    freed = []
    for store in (bpy.data.meshes, bpy.data.materials):
        for block in list(store):
            if (
                "topoformer_chain" in block
                and block.users == 0
                and not block.use_fake_user
            ):
                if store == bpy.data.materials:
                    freed.extend(_flag_actions(block))
                store.remove(block)
    for action in freed:
        if action.users == 0 and not action.use_fake_user:
            bpy.data.actions.remove(action)


def _flag_actions(mat: bpy.types.Material) -> list[bpy.types.Action]:
    """The add-on's flag-colour actions a material plays (its own and its node tree's)."""
    actions = []
    for id_block, _ in _color_targets(mat):
        target = compat.assigned_action(id_block)
        if target is not None and target.action.name.startswith(FLAGS_ACTION_PREFIX):
            actions.append(target.action)
    return actions


def world_to_object(obj: bpy.types.Object, points: np.ndarray) -> np.ndarray:
    """World positions ``[..., 3]`` in ``obj``'s own space (its ``matrix_world`` undone),
    where the keys of its bones live."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    if np.allclose(m, np.eye(4), atol=1e-9):
        return points
    inverse = np.linalg.inv(m)
    local = np.asarray(points, dtype=np.float64) @ inverse[:3, :3].T + inverse[:3, 3]
    return local.astype(np.float32)


def check_editable(context, obj: bpy.types.Object) -> None:
    """Raise before anything changes if ``obj``'s bones cannot be rebuilt (Blender enters
    Edit Mode only on a visible object of the current view layer; ``revealed`` shows a
    hidden one for the rebuild, an excluded collection is the animator's to include)."""
    if context.view_layer.objects.get(obj.name) is None:
        raise ValueError(
            f"'{obj.name}' is not in the view layer '{context.view_layer.name}' (its "
            "collection is excluded), and Predict rebuilds its bones for the predicted "
            "motion: include its collection, or delete it to predict a new follower"
        )
    if not obj.visible_get(view_layer=context.view_layer):
        raise ValueError(
            f"'{obj.name}' is not visible, and Predict rebuilds its bones for the "
            "predicted motion: show it (and its collection) first"
        )


def _layer_collections_holding(view_layer, obj) -> list:
    """The layer collections (the outliner's eye icon) on the paths to ``obj``'s
    collections."""
    wanted = set(obj.users_collection)
    found = []

    def walk(layer, path):
        here = [*path, layer]
        if layer.collection in wanted:
            found.extend(item for item in here if item not in found)
        for child in layer.children:
            walk(child, here)

    walk(view_layer.layer_collection, [])
    return found


@contextlib.contextmanager
def revealed(context, obj: bpy.types.Object):
    """``obj`` shown for the duration (Blender edits bones only of a visible object):
    hidden with H, disabled in viewports, or under a hidden collection; hidden again
    afterwards, as the animator left it. An excluded collection stays excluded."""
    view_layer = context.view_layer
    restore = []
    if view_layer.objects.get(obj.name) is not None and obj.hide_get():
        obj.hide_set(False)
        restore.append(lambda: obj.hide_set(True))
    if obj.hide_viewport:
        obj.hide_viewport = False
        restore.append(lambda: setattr(obj, "hide_viewport", True))
    for collection in _hidden_collections_above(context.scene, [obj]):
        collection.hide_viewport = False
        restore.append(lambda c=collection: setattr(c, "hide_viewport", True))
    for layer in _layer_collections_holding(view_layer, obj):
        if layer.hide_viewport:
            layer.hide_viewport = False
            restore.append(lambda item=layer: setattr(item, "hide_viewport", True))
    try:
        yield
    finally:
        for undo in reversed(restore):
            undo()


def build_rest(context, obj: bpy.types.Object, rest: dict) -> None:
    """(Re)build the edit bones of ``obj`` from ``topoformer.rest_armature`` output."""
    names = list(rest["names"])
    heads = np.asarray(rest["heads"], dtype=np.float64)
    tails = np.asarray(rest["tails"], dtype=np.float64)
    rolls = np.asarray(rest.get("rolls", np.zeros(len(names))), dtype=np.float64)
    parents = [int(p) if p is not None else -1 for p in rest["parents"]]
    ensure_object_mode(context)
    view_layer = context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        ebs = obj.data.edit_bones
        for eb in list(ebs):
            ebs.remove(eb)
        created = []
        for j, name in enumerate(names):
            eb = ebs.new(name)
            eb.head = heads[j]
            eb.tail = tails[j]
            eb.roll = rolls[j]
            eb.use_connect = False
            created.append(eb)
        for j, p in enumerate(parents):
            if p >= 0:
                created[j].parent = created[p]
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous
    for pb in obj.pose.bones:
        pb.rotation_mode = "QUATERNION"


def new_armature(context, name: str, collection) -> bpy.types.Object:
    arm = bpy.data.armatures.new(name)
    arm.display_type = "STICK"
    obj = bpy.data.objects.new(name, arm)
    obj.show_in_front = True
    collection.objects.link(obj)
    return obj


def key_pose(
    obj: bpy.types.Object, names: list[str], basis: dict, frames, action_name: str
):
    """A NEW action on ``obj`` keyed from ``topoformer.pose_basis`` output. Returns it."""
    loc = np.asarray(basis["location"], dtype=np.float32)
    rot = np.asarray(basis["rotation"], dtype=np.float32)
    frames = np.asarray(frames, dtype=np.float32)
    if loc.shape[0] != frames.shape[0] or rot.shape[:2] != loc.shape[:2]:
        raise ValueError(
            f"pose basis shapes {loc.shape}/{rot.shape} do not match {frames.shape[0]} frames"
        )
    target = compat.new_action(action_name, "OBJECT", obj.name)
    for j, name in enumerate(names):
        bone_path = f'pose.bones["{bpy.utils.escape_identifier(name)}"]'
        for k in range(3):
            fc = target.new_fcurve(f"{bone_path}.location", k, name)
            compat.set_keyframes(fc, frames, loc[:, j, k], "LINEAR")
        for k in range(4):
            fc = target.new_fcurve(f"{bone_path}.rotation_quaternion", k, name)
            compat.set_keyframes(fc, frames, rot[:, j, k], "LINEAR")
    compat.assign_action(obj, target)
    target.action["topoformer"] = True
    return target.action


def build_limbs(
    obj: bpy.types.Object,
    layout: dict,
    materials: dict[int, bpy.types.Material],
    role: str,
    collection,
    meshes: dict | None = None,
) -> None:
    """One cylinder per bone segment, parented to the parent joint's bone and stretched to
    the child joint's bone head by a Stretch To constraint (Blender evaluates both).

    ``materials`` (chain → material) must hold every chain of the layout: each limb takes
    its own chain's, whatever order they were found in. ``meshes`` (chain → mesh) are this
    person's own limb meshes to reuse; chains without one get a NEW mesh (never one found
    by name, which may be another person's)."""
    prefix = obj.name
    # The chain each bone's limb is drawn with: the core's rule (the GLB writer's too).
    chain_of = {
        (int(p), int(c)): int(k)
        for (p, c), k in zip(layout["bones"], layout["limb_chains"], strict=True)
    }
    joints = list(layout["joints"])
    missing = sorted(set(range(len(layout["chain_names"]))) - set(materials))
    if missing:
        raise ValueError(
            f"limbs of '{obj.name}': no material for the chains "
            f"{', '.join(layout['chain_names'][k] for k in missing)}"
        )
    radius = limb_radius()
    meshes = dict(meshes or {})
    for k, mat in sorted(materials.items()):
        mesh = meshes.get(k)
        if mesh is None:
            mesh = bpy.data.meshes.new(f"{prefix}.{layout['chain_names'][k]}.limb")
            bm = bmesh.new()
            bmesh.ops.create_cone(
                bm,
                cap_ends=True,
                segments=10,
                radius1=radius,
                radius2=radius,
                depth=1.0,
            )
            # Unit cylinder from the origin along +Y (a bone's axis).
            bmesh.ops.translate(bm, vec=(0.0, 0.0, 0.5), verts=bm.verts)
            bmesh.ops.rotate(
                bm, matrix=Matrix.Rotation(-math.pi / 2, 3, "X"), verts=bm.verts
            )
            bm.to_mesh(mesh)
            bm.free()
            mesh.materials.append(mat)
            mesh["topoformer_chain"] = k
        elif len(mesh.materials) == 0:
            mesh.materials.append(mat)
        elif mesh.materials[0] != mat:
            mesh.materials[0] = mat
        meshes[k] = mesh
    bones = obj.data.bones
    for (p, c), k in chain_of.items():
        pname, cname = joints[p], joints[c]
        name = f"{prefix}.{pname}-{cname}"
        limb = bpy.data.objects.new(name, meshes[k])
        collection.objects.link(limb)
        limb.parent = obj
        limb.parent_type = "BONE"
        limb.parent_bone = pname
        limb.matrix_parent_inverse = Matrix.Identity(4)
        # Bone parenting puts the child at the bone's tail; move the origin to the head.
        limb.location = (0.0, -bones[pname].length, 0.0)
        con = limb.constraints.new("STRETCH_TO")
        con.target = obj
        con.subtarget = cname
        con.head_tail = 0.0
        con.rest_length = 1.0
        con.volume = "NO_VOLUME"
        limb["topoformer_chain"] = k
        limb["topoformer_role"] = role


def limb_objects(obj: bpy.types.Object) -> list[bpy.types.Object]:
    return [c for c in obj.children if "topoformer_chain" in c]


def person_materials(obj: bpy.types.Object) -> list[bpy.types.Material]:
    """The chain materials of an armature built by the add-on, in chain order: six, or
    fewer where the animator deleted limbs (each has its chain in ``topoformer_chain``)."""
    mats: dict[int, bpy.types.Material] = {}
    for limb in limb_objects(obj):
        for slot in limb.material_slots:
            if slot.material is not None and "topoformer_chain" in slot.material:
                mats[int(slot.material["topoformer_chain"])] = slot.material
    return [mats[k] for k in sorted(mats)]


def own_materials(obj: bpy.types.Object) -> list[str]:
    """Give ``obj``'s limbs their own copy of every chain material that objects other than
    its limbs also use, before its colours are keyed or cleared: a pair duplicated with
    Shift+D shares its materials (Blender copies the meshes, not the materials), so keying
    one pair's flags would recolour the other. A limb mesh shared with such objects (Alt+D)
    is copied too, since a mesh's material slot is the mesh's. Returns the names of the
    materials copied."""
    limbs = limb_objects(obj)
    mine = set(limbs)
    chain_names = []
    with contextlib.suppress(Exception):
        chain_names = list(layout_info(obj.topoformer.layout)["chain_names"])

    def used_elsewhere(block, attribute):
        return any(
            other not in mine
            and (
                other.data == block
                if attribute == "data"
                else any(slot.material == block for slot in other.material_slots)
            )
            for other in bpy.data.objects
        )

    copied: list[str] = []
    mesh_copies: dict = {}
    for mat in person_materials(obj):
        if not used_elsewhere(mat, "material"):
            continue
        own = mat.copy()
        chain = int(mat["topoformer_chain"])
        own.name = (
            f"{obj.name}.{chain_names[chain]}" if chain < len(chain_names) else mat.name
        )
        # The copy plays the original's flag keys until they are keyed or cleared anew.
        copied.append(mat.name)
        for limb in limbs:
            for index, slot in enumerate(limb.material_slots):
                if slot.material != mat:
                    continue
                if slot.link == "DATA" and used_elsewhere(limb.data, "data"):
                    if limb.data not in mesh_copies:
                        mesh_copies[limb.data] = limb.data.copy()
                    limb.data = mesh_copies[limb.data]
                limb.material_slots[index].material = own
    return copied


def build_person(
    context,
    name: str,
    role: str,
    layout_name: str,
    motion: np.ndarray,
    fps: float,
    frame_start: int,
    collection,
    action_name: str,
) -> bpy.types.Object:
    """A new armature + limbs + action for one person of an interaction (``motion`` at
    ``fps`` frames per second, keyed one frame per scene frame)."""
    tf = module()
    layout = layout_info(layout_name)
    rest = tf.rest_armature(layout_name, motion)
    basis = tf.pose_basis(layout_name, motion, fps)
    obj = new_armature(context, name, collection)
    build_rest(context, obj, rest)
    frames = frame_start + np.arange(motion.shape[0])
    key_pose(obj, list(rest["names"]), basis, frames, action_name)
    mats = new_materials(obj.name, role, list(layout["chain_names"]))
    build_limbs(obj, layout, mats, role, collection)
    props = obj.topoformer
    props.layout = layout_name
    props.role = role
    props.frame_start = frame_start
    return obj


def update_person(
    context,
    obj: bpy.types.Object,
    layout_name: str,
    motion,
    fps,
    frame_start,
    name,
    kept: list | None = None,
):
    """Give an existing add-on armature a NEW action for ``motion``.

    If the new motion's rest pose differs from the armature's, the armature gets new
    armature data and new limbs. The armature's original (imported) action and data are
    kept with a fake user; so is an earlier prediction the animator edited or renamed
    (``prediction_changes``; ``kept`` gets ``(name, how it changed)`` for the report).
    An untouched earlier prediction is removed, so re-predicting does not pile them up in
    the file. Everything is checked, and the new data built, before the old is let go: a
    failure leaves the armature as it was.
    """
    tf = module()
    rest = tf.rest_armature(layout_name, motion)
    basis = tf.pose_basis(layout_name, motion, fps)
    rebuild = not _same_rest(obj, rest)
    ensure_object_mode(context)
    old_target = compat.assigned_action(obj)
    old_data = obj.data
    frames = frame_start + np.arange(motion.shape[0])
    try:
        if rebuild:
            with revealed(context, obj):
                check_editable(context, obj)
                obj.data = old_data.copy()
                obj.data.name = f"{obj.name}"
                obj.data[PREDICTED_KEY] = True
                build_rest(context, obj, rest)
        action = key_pose(obj, list(rest["names"]), basis, frames, name)
    except Exception:
        if obj.data is not old_data:
            new_data = obj.data
            obj.data = old_data
            bpy.data.armatures.remove(new_data)
        if old_target is not None:
            compat.assign_action(obj, old_target)
        raise
    if old_target is not None:
        old_action = old_target.action
        if PREDICTED_KEY not in old_action:
            old_action.use_fake_user = True
        elif changes := prediction_changes(old_action):
            # A prediction polished by hand is the animator's work: it must survive a
            # save and reopen, where undo can no longer bring it back.
            old_action.use_fake_user = True
            if kept is not None:
                kept.append((old_action.name, changes))
        elif old_action.users == 0:
            # An earlier prediction nobody else uses: gone now rather than at the next
            # save, so the new one takes its name instead of "<name>.001".
            bpy.data.actions.remove(old_action)
            action.name = name
    if rebuild:
        if PREDICTED_KEY not in old_data:
            old_data.use_fake_user = True
        elif old_data.users == 0:
            bpy.data.armatures.remove(old_data)
            obj.data.name = obj.name
        # Limb offsets depend on the bone lengths: rebuild them.
        layout = layout_info(layout_name)
        chain_names = list(layout["chain_names"])
        # Before the limbs below are let go: their meshes would be unused for a moment.
        remove_freed_limb_data()
        # By chain number, not by position: with some limbs deleted, the materials found
        # are fewer than the chains, and the k-th found is not chain k's. The chains whose
        # limbs are all gone get NEW materials (with their flag colours, if shown, keyed
        # again by the caller).
        mats = {
            int(mat["topoformer_chain"]): mat
            for mat in person_materials(obj)
            if 0 <= int(mat["topoformer_chain"]) < len(chain_names)
        }
        missing = [k for k in range(len(chain_names)) if k not in mats]
        if missing:
            mats.update(
                new_materials(obj.name, obj.topoformer.role, chain_names, missing)
            )
        collection = (
            obj.users_collection[0] if obj.users_collection else context.collection
        )
        # The unit cylinders do not depend on the bones: the person's own are reused,
        # so re-predicting does not pile meshes up in the file.
        meshes = {}
        for limb in limb_objects(obj):
            if limb.type == "MESH":
                meshes.setdefault(int(limb["topoformer_chain"]), limb.data)
            bpy.data.objects.remove(limb)
        build_limbs(obj, layout, mats, obj.topoformer.role, collection, meshes)
    obj.topoformer.layout = layout_name
    obj.topoformer.frame_start = frame_start
    return action


def _same_rest(obj, rest, tol=1e-5) -> bool:
    bones = obj.data.bones
    names = list(rest["names"])
    if len(bones) != len(names) or any(n not in bones for n in names):
        return False
    heads = np.asarray(rest["heads"], dtype=np.float64)
    tails = np.asarray(rest["tails"], dtype=np.float64)
    for j, n in enumerate(names):
        b = bones[n]
        if np.abs(np.array(b.head_local) - heads[j]).max() > tol:
            return False
        if np.abs(np.array(b.tail_local) - tails[j]).max() > tol:
            return False
    return True


# --------------------------------------------------------------------------- sampling
def joint_sources(obj: bpy.types.Object) -> tuple[str, list[str], list[bool]]:
    """The layout of an armature (the core's name for it, whatever spelling the Layout
    field holds: "Kinect15" and "kinect-15" are "kinect15") and, per layout joint, the bone
    (and head/tail) giving it.

    Add-on armatures have a bone per joint named after it.  Any other armature (e.g. from
    Blender's BVH importer) uses the editable mapping table ``obj.topoformer.mapping``.
    """
    props = obj.topoformer
    if not props.layout:
        raise ValueError(
            f"armature '{obj.name}' has no TopoFormer layout: choose one in the TopoFormer "
            "panel and fill its bone mapping"
        )
    layout = layout_info(props.layout)
    name = str(layout["name"])
    joints = list(layout["joints"])
    bones = obj.pose.bones
    if len(props.mapping) == 0:
        missing = [j for j in joints if j not in bones]
        if missing:
            raise ValueError(
                f"armature '{obj.name}' has no bones named {', '.join(missing[:5])}"
                f"{' …' if len(missing) > 5 else ''}: fill its bone mapping "
                "(TopoFormer panel ▸ Auto-fill mapping)"
            )
        return name, joints, [False] * len(joints)
    by_joint = {item.joint: item for item in props.mapping}
    names, tails = [], []
    for j in joints:
        item = by_joint.get(j)
        if item is None or not item.bone:
            raise ValueError(f"bone mapping of '{obj.name}': joint '{j}' has no bone")
        if item.bone not in bones:
            raise ValueError(
                f"bone mapping of '{obj.name}': joint '{j}' maps to '{item.bone}', "
                "which is not a bone of this armature"
            )
        names.append(item.bone)
        tails.append(bool(item.use_tail))
    return name, names, tails


def _hidden_collections_above(scene, objects) -> list[bpy.types.Collection]:
    """The viewport-disabled collections on the paths from the scene collection to the
    collections holding ``objects``."""
    wanted = {c for obj in objects for c in obj.users_collection}
    found: list[bpy.types.Collection] = []

    def walk(collection, path):
        for child in collection.children:
            here = [*path, child]
            if child in wanted:
                for c in here:
                    if c.hide_viewport and c not in found:
                        found.append(c)
            walk(child, here)

    walk(scene.collection, [])
    return found


def sample_joints(context, objects, frames, progress=None) -> list[np.ndarray]:
    """World positions ``[T, J, 3]`` (float32) of each armature's layout joints at ``frames``.

    Evaluates the scene at each frame (``frame_set``), so constraints, NLA and drivers are
    honoured, and reads bone heads in bulk with ``foreach_get``.  ``progress`` (a callable
    taking the finished fraction) is called every 25 frames; without it, clips longer than
    200 frames show Blender's own progress indicator.
    """
    scene = context.scene
    frames = [int(f) for f in frames]
    plans = []
    for obj in objects:
        if context.view_layer.objects.get(obj.name) is None:
            # Outside the view layer an object is not evaluated: every frame would read
            # the same unevaluated pose.
            raise ValueError(
                f"'{obj.name}' is not in the view layer '{context.view_layer.name}' (its "
                "collection is excluded), so its animation cannot be evaluated: include "
                "its collection"
            )
        _, names, tails = joint_sources(obj)
        idx = np.array([obj.pose.bones.find(n) for n in names], dtype=np.int64)
        plans.append((obj, idx, np.array(tails, dtype=bool), len(obj.pose.bones)))
    # Read into buffers for all frames and transformed once after the loop: per-frame
    # numpy work was a sixth of the sampling of a long take.
    heads = [np.empty((len(frames), p[3] * 3), dtype=np.float32) for p in plans]
    tails = [
        np.empty((len(frames), p[3] * 3), dtype=np.float32) if p[2].any() else None
        for p in plans
    ]
    worlds = [np.empty((len(frames), 4, 4), dtype=np.float32) for _ in plans]
    current = scene.frame_current
    wm = context.window_manager
    long = progress is None and len(frames) > 200
    if long:
        wm.progress_begin(0, len(frames))
    # Every frame_set evaluates what is visible; the add-on's limb meshes (Stretch To
    # constraints) cost a third of it and are not read here.
    limbs = [
        o
        for o in context.view_layer.objects
        # Objects removed earlier in this operator call are None until the view layer
        # is updated.
        if o is not None
        and "topoformer_chain" in o
        and o.type == "MESH"
        and not o.hide_viewport
    ]
    for limb in limbs:
        limb.hide_viewport = True
    # A viewport-disabled object (the monitor icon, on it or on a collection above it)
    # is left out of the depsgraph: frame_set would not move it and every frame would
    # read one frozen pose. Enabled for the sampling only, as the limbs are disabled.
    shown = [o for o in objects if o.hide_viewport]
    shown_collections = _hidden_collections_above(scene, objects)
    for item in (*shown, *shown_collections):
        item.hide_viewport = False
    try:
        for t, f in enumerate(frames):
            scene.frame_set(f)
            depsgraph = context.evaluated_depsgraph_get()
            for k, (obj, _, _, _) in enumerate(plans):
                ev = obj.evaluated_get(depsgraph)
                ev.pose.bones.foreach_get("head", heads[k][t])
                if tails[k] is not None:
                    ev.pose.bones.foreach_get("tail", tails[k][t])
                worlds[k][t] = ev.matrix_world
            if t % 25 == 0:
                if long:
                    wm.progress_update(t)
                elif progress is not None:
                    progress(t / len(frames))
    finally:
        for limb in limbs:
            limb.hide_viewport = False
        for item in (*shown, *shown_collections):
            item.hide_viewport = True
        if long:
            wm.progress_end()
        scene.frame_set(current)
    out = []
    for (_, idx, use_tail, nb), head, tail, world in zip(
        plans, heads, tails, worlds, strict=True
    ):
        pts = head.reshape(len(frames), nb, 3)[:, idx]
        if tail is not None:
            ends = tail.reshape(len(frames), nb, 3)[:, idx]
            pts = np.where(use_tail[None, :, None], ends, pts)
        # Armature space to world space (the object's own transform, per frame).
        out.append(
            np.ascontiguousarray(
                np.einsum("tij,tkj->tki", world[:, :3, :3], pts)
                + world[:, None, :3, 3],
                dtype=np.float32,
            )
        )
    return out


# --------------------------------------------------------------------------- sampling cache
#: Joints last sampled per tuple of armatures (``sample_joints_cached``): their sampling
#: state (``sampling_state``) then, and the positions. A few pairs at most, in the order
#: last used; a session's only (never saved).
_SAMPLED: dict[tuple, tuple[str, list[np.ndarray]]] = {}
_SAMPLED_PAIRS = 4

#: Interpolations whose values between keys depend on only the keys' frames and values.
_PLAIN_INTERPOLATIONS = np.array(
    [compat.interpolation_value(name) for name in ("CONSTANT", "LINEAR")], np.int32
)
_BEZIER = compat.interpolation_value("BEZIER")


def clear_sampling_cache() -> None:
    _SAMPLED.clear()


def _floats(collection, prop: str, width: int) -> bytes:
    out = np.empty(len(collection) * width, dtype=np.float32)
    collection.foreach_get(prop, out)
    return out.tobytes()


def _ints(collection, prop: str) -> bytes:
    out = np.empty(len(collection), dtype=np.int32)
    collection.foreach_get(prop, out)
    return out.tobytes()


def _curves_state(digest, action: bpy.types.Action) -> str:
    """Add what ``action`` plays to ``digest``: more than ``keys_fingerprint`` (which
    predictions store in files, so it stays as it is) — the handles and easing of keys
    whose interpolation uses them, the extrapolation, the groups' mute switches. "" or
    why its curves can play differently with none of that changed (modifiers, baked
    samples)."""
    curves = sorted(
        compat.action_fcurves(action), key=lambda fc: (fc.data_path, fc.array_index)
    )
    for fcurve in curves:
        where = f"'{action.name}' {fcurve.data_path}[{fcurve.array_index}]"
        if len(fcurve.modifiers):
            return f"the F-curve {where} has modifiers"
        if len(fcurve.sampled_points):
            return f"the F-curve {where} is baked to samples"
        points = fcurve.keyframe_points
        group_mute = fcurve.group is not None and fcurve.group.mute
        digest.update(f"{where} {len(points)} {fcurve.mute} {group_mute}".encode())
        digest.update(fcurve.extrapolation.encode())
        interpolations = compat.keyframe_interpolations(fcurve)
        digest.update(interpolations.tobytes())
        digest.update(_floats(points, "co", 2))
        plain = np.isin(interpolations, _PLAIN_INTERPOLATIONS)
        if not plain.all():
            digest.update(_floats(points, "handle_left", 2))
            digest.update(_floats(points, "handle_right", 2))
        if not (plain | (interpolations == _BEZIER)).all():
            digest.update(_ints(points, "easing"))
            for prop in ("back", "amplitude", "period"):
                digest.update(_floats(points, prop, 1))
    return ""


def _transform_state(digest, obj: bpy.types.Object) -> None:
    """An object's own transform values (animated ones as they are now: the sampling
    overwrites them, frame by frame, from their curves)."""
    digest.update(f"{obj.rotation_mode} {obj.parent_type} {obj.parent_bone}".encode())
    for prop in (
        "location",
        "rotation_euler",
        "rotation_quaternion",
        "rotation_axis_angle",
        "scale",
        "delta_location",
        "delta_rotation_euler",
        "delta_rotation_quaternion",
        "delta_scale",
    ):
        digest.update(np.array(getattr(obj, prop), dtype=np.float64).tobytes())
    digest.update(np.array(obj.matrix_parent_inverse, dtype=np.float64).tobytes())


def _animation_state(digest, id_block) -> str:
    """What plays on an ID (its action, slot and blending), or why that cannot be told
    from its curves alone (drivers, NLA strips, tweak mode)."""
    ad = id_block.animation_data
    if ad is None:
        digest.update(b"no animation")
        return ""
    if len(ad.drivers):
        return f"'{id_block.name}' has drivers"
    if ad.use_tweak_mode:
        return f"'{id_block.name}' is in NLA tweak mode"
    if ad.use_nla and any(len(track.strips) for track in ad.nla_tracks):
        return f"'{id_block.name}' plays NLA strips"
    digest.update(
        f"{ad.use_nla} {len(ad.nla_tracks)} {ad.action_blend_type} "
        f"{ad.action_extrapolation} {ad.action_influence!r}".encode()
    )
    action = ad.action
    if action is None:
        digest.update(b"no action")
        return ""
    slot = getattr(ad, "action_slot", None)
    digest.update(
        f"{action.name_full} {action.as_pointer()} "
        f"{slot.identifier if slot is not None else ''} {action.use_frame_range} "
        f"{action.use_cyclic} {action.frame_start!r} {action.frame_end!r}".encode()
    )
    return _curves_state(digest, action)


def _armature_state(digest, obj: bpy.types.Object) -> str:
    """Everything ``sample_joints`` reads of one armature, or why some of its poses can
    change with none of it changed."""
    if obj.mode == "EDIT" or obj.data.is_editmode:
        return f"'{obj.name}' is in Edit Mode"
    if len(obj.constraints):
        return f"'{obj.name}' has object constraints"
    bones = obj.pose.bones
    constrained = next((pb.name for pb in bones if len(pb.constraints)), None)
    if constrained is not None:
        return f"the bone '{constrained}' of '{obj.name}' has constraints"
    for id_block in (obj, obj.data):
        why = _animation_state(digest, id_block)
        if why:
            return why
    digest.update(
        f"{obj.name_full} {obj.as_pointer()} {obj.data.pose_position}".encode()
    )
    props = obj.topoformer
    digest.update(props.layout.encode())
    for item in props.mapping:
        digest.update(f"{item.joint}={item.bone}:{item.use_tail};".encode())
    _transform_state(digest, obj)
    # Rest bones: their matrices, lengths, parents and inheritance.
    data_bones = obj.data.bones
    digest.update(_floats(data_bones, "matrix_local", 16))
    digest.update(_floats(data_bones, "head_local", 3))
    digest.update(_floats(data_bones, "tail_local", 3))
    for bone in data_bones:
        digest.update(
            f"{bone.name}<{bone.parent.name if bone.parent else ''} "
            f"{bone.use_connect} {bone.use_inherit_rotation} {bone.inherit_scale} "
            f"{bone.use_local_location} {bone.use_relative_parent};".encode()
        )
    # Pose values (animated ones as they are now, as for the object's transform).
    for prop, width in (
        ("location", 3),
        ("rotation_quaternion", 4),
        ("rotation_euler", 3),
        ("rotation_axis_angle", 4),
        ("scale", 3),
    ):
        digest.update(_floats(bones, prop, width))
    digest.update(" ".join(pb.rotation_mode for pb in bones).encode())
    # The parents above it move it too: cached only while none is animated or
    # constrained (their transforms are then all they add).
    parent = obj.parent
    while parent is not None:
        if parent.animation_data is not None and (
            parent.animation_data.action is not None
            or len(parent.animation_data.drivers)
            or len(parent.animation_data.nla_tracks)
        ):
            return f"'{obj.name}''s parent '{parent.name}' is animated"
        if len(parent.constraints):
            return f"'{obj.name}''s parent '{parent.name}' has constraints"
        if obj.parent_type != "OBJECT":
            return f"'{obj.name}' is parented to a bone or vertex of '{parent.name}'"
        digest.update(f"{parent.name_full} {parent.as_pointer()}".encode())
        _transform_state(digest, parent)
        obj, parent = parent, parent.parent
    return ""


def sampling_state(context, objects, frames) -> tuple[str, str]:
    """A digest of everything that decides what ``sample_joints`` returns for
    ``objects`` at ``frames``: their actions' curves (keys, handles, interpolations,
    extrapolation, mute switches), the frames, the rest bones, the unkeyed transform and
    pose values, the bone mapping, the parents' transforms and the scene's time mapping.
    Equal digests: equal sampled joints.

    ``("", why)`` where some pose could change with none of that changed — constraints
    (on the object, a bone or a parent), drivers, NLA strips, F-curve modifiers, an
    animated parent, Edit Mode, frame-change handlers: such a pair is sampled every
    time."""
    handlers = bpy.app.handlers
    if len(handlers.frame_change_pre) or len(handlers.frame_change_post):
        # A script run at every frame change may pose the bones itself.
        return "", "frame-change handlers are registered (a script may pose the bones)"
    digest = hashlib.sha256()
    sc = context.scene
    digest.update(
        f"{sc.name_full} {sc.as_pointer()} {sc.render.frame_map_old} "
        f"{sc.render.frame_map_new}".encode()
    )
    digest.update(np.asarray(frames, dtype=np.int64).tobytes())
    for obj in objects:
        why = _armature_state(digest, obj)
        if why:
            return "", why
    return digest.hexdigest(), ""


def sample_joints_cached(context, objects, frames) -> tuple[list[np.ndarray], bool]:
    """``sample_joints`` of ``objects`` at ``frames``, or the joints sampled last time
    for them when nothing they depend on has changed since (``sampling_state``): Show
    Interpenetrations and the export of an unchanged pair do not evaluate the scene
    frame by frame again. Returns ``(joints, whether they came from the cache)``; the
    arrays are the caller's own copies."""
    key = tuple((obj.name_full, obj.as_pointer()) for obj in objects)
    state, _ = sampling_state(context, objects, frames)
    if any(context.view_layer.objects.get(obj.name) is None for obj in objects):
        # Refused by the sampling as ever (Blender does not evaluate such an object),
        # even though the joints it played before are still known.
        state = ""
    hit = _SAMPLED.pop(key, None)
    if state and hit is not None and hit[0] == state:
        _SAMPLED[key] = hit
        return [a.copy() for a in hit[1]], True
    # The state is taken before sampling, which changes only animated values (and puts
    # them back at the current frame).
    out = sample_joints(context, objects, frames)
    if state:
        _SAMPLED[key] = (state, [a.copy() for a in out])
        while len(_SAMPLED) > _SAMPLED_PAIRS:
            _SAMPLED.pop(next(iter(_SAMPLED)))
    return out, False


# --------------------------------------------------------------------------- colours
def _color_targets(mat: bpy.types.Material):
    """(id, data path) pairs whose colour is keyed for a material."""
    targets = [(mat, "diffuse_color")]
    socket = compat.principled_base_color_input(mat)
    if socket is not None:
        targets.append((mat.node_tree, socket.path_from_id("default_value")))
    return targets


def clear_flag_colors(mat: bpy.types.Material) -> None:
    """Remove the add-on's flag keys from a material and restore its own colour."""
    for id_block, _ in _color_targets(mat):
        target = compat.assigned_action(id_block)
        if target is not None and target.action.name.startswith(FLAGS_ACTION_PREFIX):
            action = target.action
            id_block.animation_data.action = None
            if action.users == 0:
                bpy.data.actions.remove(action)
    color = tuple(mat.get("topoformer_color", mat.diffuse_color))
    mat.diffuse_color = color
    socket = compat.principled_base_color_input(mat)
    if socket is not None:
        socket.default_value = color


def key_flag_colors(
    mat: bpy.types.Material, frames: np.ndarray, flagged: np.ndarray
) -> None:
    """Key a material's colour to red where ``flagged`` and its own colour elsewhere.

    CONSTANT interpolation holds a key until the next one, so only the first frame, the
    frames where the flag changes and the last frame are keyed: a two-minute take at
    120 fps costs a few keys per limb instead of 14 400.
    """
    clear_flag_colors(mat)
    frames = np.asarray(frames)
    flagged = np.asarray(flagged, dtype=bool)
    if frames.shape != flagged.shape or frames.ndim != 1:
        raise ValueError(
            f"frames {frames.shape} and flags {flagged.shape} must be equal 1-D shapes"
        )
    keep = np.zeros(len(frames), dtype=bool)
    if len(frames):
        keep[0] = keep[-1] = True
        keep[1:] |= flagged[1:] != flagged[:-1]
    frames, flagged = frames[keep], flagged[keep]
    own = np.array(mat.get("topoformer_color", mat.diffuse_color), dtype=np.float32)
    red = np.array(flag_color(), dtype=np.float32)
    colors = np.where(flagged[:, None], red, own)
    for id_block, path in _color_targets(mat):
        id_type = "MATERIAL" if id_block == mat else "NODETREE"
        suffix = "" if id_block == mat else " (nodes)"
        target = compat.new_action(
            f"{FLAGS_ACTION_PREFIX} {mat.name}{suffix}", id_type, mat.name
        )
        for k in range(4):
            fc = target.new_fcurve(path, k)
            compat.set_keyframes(fc, frames, colors[:, k], "CONSTANT")
        compat.assign_action(id_block, target)


def shows_flag_colors(mat: bpy.types.Material) -> bool:
    """Whether the add-on's flag keys drive a material's colour."""
    return bool(_flag_actions(mat))


def pair_shows_flag_colors(obj: bpy.types.Object) -> bool:
    """Whether ``obj`` or its partner shows interpenetration colours."""
    people = [obj, partner_of(obj)]
    return any(
        shows_flag_colors(mat)
        for person in people
        if person is not None
        for mat in person_materials(person)
    )


def flagged_frames(mat: bpy.types.Material) -> np.ndarray | None:
    """Whole frames on which a material shows the flag colour (for tests and the UI).

    The keys mark only where the colour changes (``key_flag_colors``); each key holds
    until the next, so a red key stands for every frame up to the next key.
    """
    target = compat.assigned_action(mat)
    if target is None or not target.action.name.startswith(FLAGS_ACTION_PREFIX):
        return None
    keys, g = compat.fcurve_values(target.find_fcurve("diffuse_color", 1))
    r = compat.fcurve_values(target.find_fcurve("diffuse_color", 0))[1]
    b = compat.fcurve_values(target.find_fcurve("diffuse_color", 2))[1]
    flag = flag_color()
    red = (
        (np.abs(r - flag[0]) < 1e-6)
        & (np.abs(g - flag[1]) < 1e-6)
        & (np.abs(b - flag[2]) < 1e-6)
    )
    keys = np.rint(keys).astype(np.int64)
    ends = np.append(keys[1:], keys[-1] + 1) if len(keys) else keys
    spans = [np.arange(k, end) for k, end, on in zip(keys, ends, red) if on]
    return np.concatenate(spans) if spans else np.empty(0, dtype=np.int64)
