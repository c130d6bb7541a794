//! Bone rotations and root translation from joint positions: the one rig shared by the
//! Blender add-on (pose-bone keyframes) and the glTF writer (node TRS channels).
//!
//! A bone (glTF node) per joint. Joint `j`'s bone has its head at joint `j`, its parent is
//! the bone of `j`'s parent joint, and it points toward `j`'s first child (first in
//! `layout.bones` order). A leaf's bone points along its parent's bone.
//!
//! - **Rest pose** ([`rest_pose`]): the root head at the root joint of frame 0; every other
//!   head at its parent's head plus the bone's *mean length over the motion* along its
//!   *frame-0 direction*. Bone directions are the frame-0 directions (`j` → first child).
//! - **Per frame** ([`pose`]): the world rotation `W_j` of a bone is the minimal (swing)
//!   rotation that takes the parent-carried rest direction `W_parent · d_j` to the current
//!   direction (the root: its rest direction to its current one), turned about the bone by
//!   the twist that keeps it near its rotation of the frame before where that swing flips,
//!   a twist that then unwinds at up to [`TWIST_UNWIND_DEG_PER_SECOND`] degrees a second
//!   of the motion (so the frames are rigged in order, at the motion's frame rate); a leaf
//!   inherits its parent's rotation, a degenerate (zero-length) bone keeps its last.
//!   Local rotation `q_j = W_parent⁻¹ · W_j`, local translation
//!   `t_j = W_parent⁻¹ · (p_j − p_parent)`, root translation `p_root`. Because the
//!   translation carries the actual offset, forward kinematics reproduces every joint
//!   exactly even though bone lengths vary per frame.
//! - [`LocalTrs`] is glTF's node TRS (rest node rotations are identity, bind pose = the rest
//!   heads); [`PoseBasis`] is Blender's pose-bone basis (`location`, `rotation_quaternion`
//!   in w, x, y, z) for edit bones built from [`RestPose::heads`], [`RestPose::tails`] and
//!   roll 0 ([`RestPose::matrices`] is the `bone.matrix_local` Blender then computes).
//!
//! Decisions and their reasons: `docs/rig.md`.

use glam::{Affine3A, Mat3, Quat, Vec3, Vec3A};
use ndarray::{Array3, ArrayView3};

use crate::error::{Error, Result};
use crate::interaction::check_motion;
use crate::skeleton::Layout;

/// Segments shorter than this (metres) have no usable direction.
const DEGENERATE: f32 = 1e-6;
/// Shortest rest length given to a bone (metres), so that a bone is never zero-length in
/// Blender (which deletes zero-length bones).
pub const MIN_BONE_LENGTH: f32 = 0.02;

/// The rest (bind) pose of one person's armature, in armature space (metres, Z up).
#[derive(Debug, Clone, PartialEq)]
pub struct RestPose {
    /// Joint (bone) names, in joint order.
    pub names: Vec<&'static str>,
    /// Parent bone of each bone (`None` for the root).
    pub parents: Vec<Option<usize>>,
    /// The child joint each bone points to (`None` for leaves).
    pub first_child: Vec<Option<usize>>,
    /// Bone heads `[J]`.
    pub heads: Vec<Vec3>,
    /// Bone tails `[J]`: `head + length · direction`.
    pub tails: Vec<Vec3>,
    /// Unit rest directions `[J]`.
    pub directions: Vec<Vec3>,
    /// Rest lengths `[J]` (≥ [`MIN_BONE_LENGTH`]).
    pub lengths: Vec<f32>,
    /// Processing order: parents before children (the root first).
    pub order: Vec<usize>,
}

impl RestPose {
    pub fn joint_count(&self) -> usize {
        self.heads.len()
    }

    /// Blender's roll of every edit bone: always 0 (the rest matrices below assume it).
    pub fn rolls(&self) -> Vec<f32> {
        vec![0.0; self.joint_count()]
    }

    /// The armature-space rest matrix of each bone as Blender computes it from head, tail
    /// and roll 0 (`bone.matrix_local`): Y along the bone, translation at the head.
    pub fn matrices(&self) -> Vec<Affine3A> {
        self.heads
            .iter()
            .zip(&self.directions)
            .map(|(&h, &d)| Affine3A::from_mat3_translation(blender_bone_matrix(d), h))
            .collect()
    }
}

/// glTF-style local TRS of each node per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalTrs {
    /// `[T, J, 3]` local translation (root: world position of the root joint).
    pub translation: Array3<f32>,
    /// `[T, J, 4]` local rotation quaternion, **x, y, z, w** (glTF order).
    pub rotation: Array3<f32>,
}

/// Blender pose-bone basis per frame (bones with `use_connect = False`, default inherit
/// settings and local location).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseBasis {
    /// `[T, J, 3]` `pose_bone.location`.
    pub location: Array3<f32>,
    /// `[T, J, 4]` `pose_bone.rotation_quaternion`, **w, x, y, z** (Blender order).
    pub rotation: Array3<f32>,
}

/// Per-frame pose: the world rotation of each bone.
#[derive(Debug, Clone)]
pub struct Pose {
    joints: usize,
    /// `T · J` world rotations, frame-major (relative to the rest pose, whose node rotations
    /// are identity).
    world: Vec<Quat>,
}

impl Pose {
    /// World rotation of bone `j` at frame `t`.
    pub fn world(&self, t: usize, j: usize) -> Quat {
        self.world[t * self.joints + j]
    }

    /// The world rotations of frame `t`, `[J]`.
    pub fn frame(&self, t: usize) -> &[Quat] {
        &self.world[t * self.joints..(t + 1) * self.joints]
    }

    pub fn frames(&self) -> usize {
        self.world.len() / self.joints.max(1)
    }
}

/// A `[T, J, 3]` motion as one contiguous slice (copied only when not already contiguous).
struct Flat<'a> {
    data: std::borrow::Cow<'a, [f32]>,
    joints: usize,
}

impl<'a> Flat<'a> {
    fn new<'b: 'a>(motion: &'a ArrayView3<'b, f32>) -> Self {
        let joints = motion.shape()[1];
        let data = match motion.as_slice() {
            Some(s) => std::borrow::Cow::Borrowed(s),
            None => std::borrow::Cow::Owned(motion.iter().copied().collect()),
        };
        Flat { data, joints }
    }

    #[inline]
    fn at(&self, t: usize, j: usize) -> Vec3 {
        let i = (t * self.joints + j) * 3;
        Vec3::new(self.data[i], self.data[i + 1], self.data[i + 2])
    }
}

fn first_children(layout: &Layout) -> Vec<Option<usize>> {
    let mut first = vec![None; layout.joint_count()];
    for &(p, c) in layout.bones {
        if first[p].is_none() {
            first[p] = Some(c);
        }
    }
    first
}

fn order(layout: &Layout) -> Vec<usize> {
    let mut order = Vec::with_capacity(layout.joint_count());
    order.push(layout.root);
    order.extend(layout.bones.iter().map(|&(_, c)| c));
    order
}

/// Computes the rest pose of `motion` (`[T, J, 3]`, metres) for `layout`.
pub fn rest_pose(layout: &Layout, motion: ArrayView3<f32>) -> Result<RestPose> {
    check_motion(motion, layout.joint_count(), "motion")?;
    let n = layout.joint_count();
    let frames = motion.shape()[0];
    let flat = Flat::new(&motion);
    let parents = layout.parents();
    let first_child = first_children(layout);
    let order = order(layout);

    // Mean length of every parent→child segment over the motion.
    let mut seg_len = vec![0.0f64; n]; // indexed by child joint
    for t in 0..frames {
        for &(p, c) in layout.bones {
            seg_len[c] += (flat.at(t, c) - flat.at(t, p)).length() as f64;
        }
    }
    let seg_len: Vec<f32> = seg_len.iter().map(|s| (s / frames as f64) as f32).collect();

    let mut directions = vec![Vec3::Z; n];
    let mut lengths = vec![MIN_BONE_LENGTH; n];
    for &j in &order {
        let inherited = parents[j].map(|p| directions[p]).unwrap_or(Vec3::Z);
        match first_child[j] {
            Some(c) => {
                let v = flat.at(0, c) - flat.at(0, j);
                directions[j] = if v.length() > DEGENERATE {
                    v.normalize()
                } else {
                    inherited
                };
                lengths[j] = seg_len[c].max(MIN_BONE_LENGTH);
            }
            None => {
                directions[j] = inherited;
                lengths[j] = seg_len[j].max(MIN_BONE_LENGTH);
            }
        }
    }

    let mut heads = vec![Vec3::ZERO; n];
    heads[layout.root] = flat.at(0, layout.root);
    for &(p, c) in layout.bones {
        let v = flat.at(0, c) - flat.at(0, p);
        let dir = if v.length() > DEGENERATE {
            v.normalize()
        } else {
            directions[p]
        };
        heads[c] = heads[p] + dir * seg_len[c];
    }
    let tails = heads
        .iter()
        .zip(directions.iter().zip(&lengths))
        .map(|(&h, (&d, &l))| h + d * l)
        .collect();

    Ok(RestPose {
        names: layout.joints.to_vec(),
        parents,
        first_child,
        heads,
        tails,
        directions,
        lengths,
        order,
    })
}

fn check_rest(layout: &Layout, rest: &RestPose) -> Result<()> {
    if rest.joint_count() != layout.joint_count() {
        return Err(Error::Shape(format!(
            "rest pose has {} bones, layout {} has {} joints",
            rest.joint_count(),
            layout.id,
            layout.joint_count()
        )));
    }
    Ok(())
}

/// How fast (degrees per second of the motion) a bone's twist, taken on where its minimal
/// swing flipped, unwinds back to the minimal swing: in time, not per frame, so that a
/// motion rigs alike at any frame rate (3° a frame at SBU's 15 fps).
pub const TWIST_UNWIND_DEG_PER_SECOND: f32 = 45.0;

/// The unwinding step of one frame (radians) at `fps` frames per second, after checking it.
fn unwind_per_frame(fps: f32) -> Result<f32> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::InvalidInput(format!(
            "the rig needs the motion's frame rate, a positive number of frames per second, \
             got {fps}"
        )));
    }
    Ok(TWIST_UNWIND_DEG_PER_SECOND.to_radians() / fps)
}

/// World rotations `w` `[J]` of frame `t`, given frame `t - 1`'s (`None` at the first).
///
/// Each bone takes the minimal swing from its parent-carried rest direction to its current
/// one, turned about the bone (which moves no joint) by the twist that keeps it nearest to
/// its previous frame's rotation, less an unwinding step ([`keep_twist`]). Where the
/// direction passes near the opposite of the carried one the minimal swing flips by up to
/// half a turn about the bone within a frame (a shoulder that turned 167° while its arm
/// moved 35°, on SBU); the kept twist makes the rotation follow the joints smoothly there,
/// and it unwinds by up to `step` radians a frame, so that elsewhere the rotation is the
/// minimal swing.
#[inline]
fn world_frame(
    rest: &RestPose,
    flat: &Flat,
    t: usize,
    previous: Option<&[Quat]>,
    step: f32,
    w: &mut [Quat],
) {
    for &j in &rest.order {
        let parent_rot = rest.parents[j].map(|p| w[p]).unwrap_or(Quat::IDENTITY);
        w[j] = match rest.first_child[j] {
            Some(c) => {
                let v = flat.at(t, c) - flat.at(t, j);
                let len = v.length();
                if len > DEGENERATE {
                    let u = v / len;
                    let carried = (parent_rot * rest.directions[j]).normalize();
                    let swing = (Quat::from_rotation_arc(carried, u) * parent_rot).normalize();
                    match previous {
                        Some(before) => keep_twist(swing, before[j], carried, u, step),
                        None => swing,
                    }
                } else {
                    // No direction this frame: hold the last rotation (the joints are exact
                    // either way; the parent's would jump back when the bone reappears).
                    previous.map_or(parent_rot, |before| before[j])
                }
            }
            None => parent_rot,
        };
    }
}

/// `swing` turned about the unit bone direction `u` by the twist that brings it nearest to
/// `previous`, unwound toward zero by up to `step` radians: the full step where
/// the bone points along its carried rest direction, none where it points opposite. There
/// the minimal swing itself turns fast about the bone as the direction wanders, and
/// unwinding toward it would spin the bone for as long as it is held there (arms kept
/// overhead from a rest pose hanging down).
fn keep_twist(swing: Quat, previous: Quat, carried: Vec3, u: Vec3, step: f32) -> Quat {
    // The rotation that takes `swing` to `previous`, and its twist about `u`.
    let delta = previous * swing.conjugate();
    let along = Vec3::new(delta.x, delta.y, delta.z).dot(u);
    let rate = step * (1.0 + carried.dot(u)).clamp(0.0, 2.0) * 0.5;
    // Most frames: a twist within the unwinding step, the minimal swing itself. The twist is
    // 2·atan2(along, w) and tan(x) > x, so this test never takes a larger twist for one
    // within the step, and spares the trigonometry of the rest of the function.
    if along.abs() <= delta.w.abs() * (0.5 * rate) {
        return swing;
    }
    let mut angle = 2.0 * along.atan2(delta.w);
    if angle > std::f32::consts::PI {
        angle -= std::f32::consts::TAU;
    } else if angle < -std::f32::consts::PI {
        angle += std::f32::consts::TAU;
    }
    let unwound = angle - angle.signum() * angle.abs().min(rate);
    if unwound == 0.0 {
        return swing;
    }
    (Quat::from_axis_angle(u, unwound) * swing).normalize()
}

/// The world rotation of every bone in every frame, frame-major `[T · J]`: frame by frame,
/// since each frame's twist depends on the one before ([`world_frame`]).
fn world_rotations(rest: &RestPose, flat: &Flat, frames: usize, step: f32) -> Vec<Quat> {
    let n = rest.joint_count();
    let mut world = vec![Quat::IDENTITY; frames * n];
    for t in 0..frames {
        let (before, now) = world.split_at_mut(t * n);
        let previous = t.checked_sub(1).map(|p| &before[p * n..(p + 1) * n]);
        world_frame(rest, flat, t, previous, step, &mut now[..n]);
    }
    world
}

fn check_inputs(layout: &Layout, rest: &RestPose, motion: &ArrayView3<f32>) -> Result<()> {
    check_motion(motion.view(), layout.joint_count(), "motion")?;
    check_rest(layout, rest)
}

/// World rotation of every bone at every frame of a motion at `fps` frames per second.
pub fn pose(layout: &Layout, rest: &RestPose, motion: ArrayView3<f32>, fps: f32) -> Result<Pose> {
    check_inputs(layout, rest, &motion)?;
    let step = unwind_per_frame(fps)?;
    let n = layout.joint_count();
    let frames = motion.shape()[0];
    let flat = Flat::new(&motion);
    let world = world_rotations(rest, &flat, frames, step);
    Ok(Pose { joints: n, world })
}

/// Frames per thread below which the work stays on the calling thread.
const FRAMES_PER_THREAD: usize = 2048;

/// Runs `f(frame, items)` over every frame of `out` (`width` items per frame), splitting the
/// frames over the available cores for long motions. Frames are independent.
fn par_frames<T: Send>(out: &mut [T], width: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    if width == 0 {
        return;
    }
    let frames = out.len() / width;
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(8)
        .min(frames / FRAMES_PER_THREAD)
        .max(1);
    if threads == 1 {
        for (t, items) in out.chunks_exact_mut(width).enumerate() {
            f(t, items);
        }
        return;
    }
    let per = frames.div_ceil(threads);
    std::thread::scope(|scope| {
        for (k, block) in out.chunks_mut(per * width).enumerate() {
            let f = &f;
            scope.spawn(move || {
                for (i, items) in block.chunks_exact_mut(width).enumerate() {
                    f(k * per + i, items);
                }
            });
        }
    });
}

/// glTF local TRS of each node per frame of a motion at `fps` frames per second.
pub fn local_trs(
    layout: &Layout,
    rest: &RestPose,
    motion: ArrayView3<f32>,
    fps: f32,
) -> Result<LocalTrs> {
    check_inputs(layout, rest, &motion)?;
    let step = unwind_per_frame(fps)?;
    let n = layout.joint_count();
    let frames = motion.shape()[0];
    let flat = Flat::new(&motion);
    let mut local = vec![(Vec3::ZERO, Quat::IDENTITY); frames * n];
    let world = world_rotations(rest, &flat, frames, step);
    par_frames(&mut local, n, |t, out| {
        let w = &world[t * n..(t + 1) * n];
        for (j, slot) in out.iter_mut().enumerate() {
            *slot = match rest.parents[j] {
                None => (flat.at(t, j), w[j]),
                Some(p) => {
                    let inv = w[p].conjugate();
                    (
                        inv * (flat.at(t, j) - flat.at(t, p)),
                        (inv * w[j]).normalize(),
                    )
                }
            };
        }
    });
    let mut tr_out = Vec::with_capacity(frames * n * 3);
    let mut rot_out = Vec::with_capacity(frames * n * 4);
    for (i, &(tr, q)) in local.iter().enumerate() {
        // Same hemisphere as this joint's (already corrected) quaternion of the previous frame.
        let q = if i >= n {
            let p = &rot_out[(i - n) * 4..(i - n) * 4 + 4];
            if p[0] * q.x + p[1] * q.y + p[2] * q.z + p[3] * q.w < 0.0 {
                -q
            } else {
                q
            }
        } else {
            q
        };
        tr_out.extend_from_slice(&tr.to_array());
        rot_out.extend_from_slice(&q.to_array());
    }
    let translation =
        Array3::from_shape_vec((frames, n, 3), tr_out).map_err(|e| Error::Shape(e.to_string()))?;
    let rotation =
        Array3::from_shape_vec((frames, n, 4), rot_out).map_err(|e| Error::Shape(e.to_string()))?;
    Ok(LocalTrs {
        translation,
        rotation,
    })
}

/// A rigid transform as rotation + translation.
#[derive(Debug, Clone, Copy)]
struct Rigid {
    q: Quat,
    t: Vec3,
}

impl Rigid {
    const IDENTITY: Rigid = Rigid {
        q: Quat::IDENTITY,
        t: Vec3::ZERO,
    };

    #[inline]
    fn mul(self, o: Rigid) -> Rigid {
        Rigid {
            q: self.q * o.q,
            t: self.t + self.q * o.t,
        }
    }

    #[inline]
    fn inverse(self) -> Rigid {
        let qi = self.q.conjugate();
        Rigid {
            q: qi,
            t: -(qi * self.t),
        }
    }
}

/// Blender's pose-bone basis per frame for an armature built from `rest`, of a motion at
/// `fps` frames per second.
pub fn pose_basis(
    layout: &Layout,
    rest: &RestPose,
    motion: ArrayView3<f32>,
    fps: f32,
) -> Result<PoseBasis> {
    check_inputs(layout, rest, &motion)?;
    let step = unwind_per_frame(fps)?;
    let n = layout.joint_count();
    let frames = motion.shape()[0];
    let rest_rigid: Vec<Rigid> = rest
        .heads
        .iter()
        .zip(&rest.directions)
        .map(|(&h, &d)| Rigid {
            q: Quat::from_mat3(&blender_bone_matrix(d)).normalize(),
            t: h,
        })
        .collect();
    // parent_rest⁻¹ · rest, constant over the motion (root: the rest matrix itself).
    let rel: Vec<Rigid> = (0..n)
        .map(|j| match rest.parents[j] {
            None => rest_rigid[j],
            Some(p) => rest_rigid[p].inverse().mul(rest_rigid[j]),
        })
        .collect();
    let flat = Flat::new(&motion);
    let mut basis = vec![Rigid::IDENTITY; frames * n];
    let world = world_rotations(rest, &flat, frames, step);
    par_frames(&mut basis, n, |t, out| {
        let w = &world[t * n..(t + 1) * n];
        let mut posed = vec![Rigid::IDENTITY; n];
        for &j in &rest.order {
            // Target armature-space pose: rotation W_j · rest rotation, head at p_j.
            let target = Rigid {
                q: w[j] * rest_rigid[j].q,
                t: flat.at(t, j),
            };
            let base = match rest.parents[j] {
                None => rel[j],
                Some(p) => posed[p].mul(rel[j]),
            };
            // basis = base⁻¹ · target.
            let qi = base.q.conjugate();
            out[j] = Rigid {
                q: (qi * target.q).normalize(),
                t: qi * (target.t - base.t),
            };
            posed[j] = target;
        }
    });
    let mut loc_out = Vec::with_capacity(frames * n * 3);
    let mut rot_out: Vec<f32> = Vec::with_capacity(frames * n * 4);
    for (i, b) in basis.iter().enumerate() {
        let q = b.q;
        // Same hemisphere as this joint's (already corrected) quaternion of the previous frame.
        let q = if i >= n {
            let p = &rot_out[(i - n) * 4..(i - n) * 4 + 4];
            if p[0] * q.w + p[1] * q.x + p[2] * q.y + p[3] * q.z < 0.0 {
                -q
            } else {
                q
            }
        } else {
            q
        };
        loc_out.extend_from_slice(&b.t.to_array());
        rot_out.extend_from_slice(&[q.w, q.x, q.y, q.z]);
    }
    let location =
        Array3::from_shape_vec((frames, n, 3), loc_out).map_err(|e| Error::Shape(e.to_string()))?;
    let rotation =
        Array3::from_shape_vec((frames, n, 4), rot_out).map_err(|e| Error::Shape(e.to_string()))?;
    Ok(PoseBasis { location, rotation })
}

/// Forward kinematics of glTF local TRS: joint world positions `[T, J, 3]`.
pub fn forward_kinematics(layout: &Layout, rest: &RestPose, trs: &LocalTrs) -> Result<Array3<f32>> {
    check_rest(layout, rest)?;
    let (frames, n) = (trs.translation.shape()[0], trs.translation.shape()[1]);
    if n != layout.joint_count() || trs.rotation.shape() != [frames, n, 4] {
        return Err(Error::Shape(format!(
            "local TRS has shapes {:?} and {:?} for a {}-joint layout",
            trs.translation.shape(),
            trs.rotation.shape(),
            layout.joint_count()
        )));
    }
    let mut out = Array3::<f32>::zeros((frames, n, 3));
    let mut rot = vec![Quat::IDENTITY; n];
    let mut pos = vec![Vec3::ZERO; n];
    for t in 0..frames {
        for &j in &rest.order {
            let tr = Vec3::new(
                trs.translation[[t, j, 0]],
                trs.translation[[t, j, 1]],
                trs.translation[[t, j, 2]],
            );
            let q = Quat::from_xyzw(
                trs.rotation[[t, j, 0]],
                trs.rotation[[t, j, 1]],
                trs.rotation[[t, j, 2]],
                trs.rotation[[t, j, 3]],
            );
            match rest.parents[j] {
                None => {
                    pos[j] = tr;
                    rot[j] = q;
                }
                Some(p) => {
                    pos[j] = pos[p] + rot[p] * tr;
                    rot[j] = rot[p] * q;
                }
            }
            for k in 0..3 {
                out[[t, j, k]] = pos[j][k];
            }
        }
    }
    Ok(out)
}

/// Forward kinematics of Blender pose bases: pose-bone head positions `[T, J, 3]` in
/// armature space, exactly as Blender evaluates them.
pub fn blender_forward_kinematics(
    layout: &Layout,
    rest: &RestPose,
    basis: &PoseBasis,
) -> Result<Array3<f32>> {
    check_rest(layout, rest)?;
    let (frames, n) = (basis.location.shape()[0], basis.location.shape()[1]);
    if n != layout.joint_count() || basis.rotation.shape() != [frames, n, 4] {
        return Err(Error::Shape(format!(
            "pose basis has shapes {:?} and {:?} for a {}-joint layout",
            basis.location.shape(),
            basis.rotation.shape(),
            layout.joint_count()
        )));
    }
    let rest_m = rest.matrices();
    let mut out = Array3::<f32>::zeros((frames, n, 3));
    let mut posed = vec![Affine3A::IDENTITY; n];
    for t in 0..frames {
        for &j in &rest.order {
            let loc = Vec3::new(
                basis.location[[t, j, 0]],
                basis.location[[t, j, 1]],
                basis.location[[t, j, 2]],
            );
            let q = Quat::from_xyzw(
                basis.rotation[[t, j, 1]],
                basis.rotation[[t, j, 2]],
                basis.rotation[[t, j, 3]],
                basis.rotation[[t, j, 0]],
            )
            .normalize();
            let local = Affine3A::from_rotation_translation(q, loc);
            posed[j] = match rest.parents[j] {
                None => rest_m[j] * local,
                Some(p) => posed[p] * (rest_m[p].inverse() * rest_m[j]) * local,
            };
            let head = posed[j].translation;
            out[[t, j, 0]] = head.x;
            out[[t, j, 1]] = head.y;
            out[[t, j, 2]] = head.z;
        }
    }
    Ok(out)
}

/// Blender's `vec_roll_to_mat3_normalized(nor, roll = 0)`: the rest rotation of a bone whose
/// Y axis is `nor` (columns X, Y, Z).
pub fn blender_bone_matrix(nor: Vec3) -> Mat3 {
    const SAFE_THRESHOLD: f32 = 6.1e-3;
    const CRITICAL_THRESHOLD: f32 = 2.5e-4;
    let (x, y, z) = (nor.x, nor.y, nor.z);
    let mut theta = 1.0 + y;
    let theta_alt = x * x + z * z;
    if theta > SAFE_THRESHOLD || theta_alt > CRITICAL_THRESHOLD * CRITICAL_THRESHOLD {
        if theta <= SAFE_THRESHOLD {
            theta = theta_alt * 0.5 + theta_alt * theta_alt * 0.125;
        }
        Mat3::from_cols(
            Vec3::new(1.0 - x * x / theta, -x, -x * z / theta),
            Vec3::new(x, y, z),
            Vec3::new(-x * z / theta, -z, 1.0 - z * z / theta),
        )
    } else {
        Mat3::from_cols(
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::new(0.0, -1.0, 0.0),
            Vec3::Z,
        )
    }
}

/// Largest distance between two `[T, J, 3]` arrays (for tests and checks).
pub fn max_distance(a: ArrayView3<f32>, b: ArrayView3<f32>) -> f32 {
    let mut worst = 0.0f32;
    for (pa, pb) in a.outer_iter().zip(b.outer_iter()) {
        for (ja, jb) in pa.outer_iter().zip(pb.outer_iter()) {
            let d = Vec3A::new(ja[0] - jb[0], ja[1] - jb[1], ja[2] - jb[2]).length();
            worst = worst.max(d);
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::LayoutId;

    /// SBU's frame rate, at which the twist unwinds 3° a frame.
    const FPS: f32 = 15.0;

    fn joint(motion: &ArrayView3<f32>, t: usize, j: usize) -> Vec3 {
        Vec3::new(motion[[t, j, 0]], motion[[t, j, 1]], motion[[t, j, 2]])
    }

    /// Small deterministic generator (xorshift64*), so tests need no extra crates.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
            (v >> 40) as f32 / (1u64 << 24) as f32
        }
        fn sym(&mut self) -> f32 {
            2.0 * self.next() - 1.0
        }
        fn unit(&mut self) -> Vec3 {
            loop {
                let v = Vec3::new(self.sym(), self.sym(), self.sym());
                if v.length() > 0.1 && v.length() <= 1.0 {
                    return v.normalize();
                }
            }
        }
    }

    /// A random motion: every bone a random direction per frame, lengths varying by ±30 %.
    fn random_motion(layout: &Layout, frames: usize, seed: u64) -> Array3<f32> {
        let mut rng = Rng(seed);
        let n = layout.joint_count();
        let base: Vec<f32> = (0..n).map(|_| 0.1 + 0.4 * rng.next()).collect();
        let mut m = Array3::<f32>::zeros((frames, n, 3));
        for t in 0..frames {
            let root = Vec3::new(rng.sym(), rng.sym(), 1.0 + rng.sym() * 0.2);
            m.slice_mut(ndarray::s![t, layout.root, ..])
                .assign(&ndarray::arr1(&root.to_array()));
            for &(p, c) in layout.bones {
                let len = base[c] * (1.0 + 0.3 * rng.sym());
                let pp = joint(&m.view(), t, p);
                let pc = pp + rng.unit() * len;
                m.slice_mut(ndarray::s![t, c, ..])
                    .assign(&ndarray::arr1(&pc.to_array()));
            }
        }
        m
    }

    #[test]
    fn gltf_fk_reproduces_joints() {
        for (k, id) in LayoutId::ALL.into_iter().enumerate() {
            let layout = id.layout();
            let motion = random_motion(layout, 200, 7 + k as u64);
            let rest = rest_pose(layout, motion.view()).unwrap();
            let trs = local_trs(layout, &rest, motion.view(), FPS).unwrap();
            let fk = forward_kinematics(layout, &rest, &trs).unwrap();
            let err = max_distance(fk.view(), motion.view());
            assert!(err < 1e-5, "{id}: FK error {err} m");
        }
    }

    #[test]
    fn blender_fk_reproduces_joints() {
        for (k, id) in LayoutId::ALL.into_iter().enumerate() {
            let layout = id.layout();
            let motion = random_motion(layout, 200, 99 + k as u64);
            let rest = rest_pose(layout, motion.view()).unwrap();
            let basis = pose_basis(layout, &rest, motion.view(), FPS).unwrap();
            let fk = blender_forward_kinematics(layout, &rest, &basis).unwrap();
            let err = max_distance(fk.view(), motion.view());
            assert!(err < 1e-5, "{id}: Blender FK error {err} m");
        }
    }

    /// The synthetic leader's first pose held for `frames` frames, but for the right arm,
    /// straight along `direction(t)` from the shoulder; and the right shoulder's index.
    fn right_arm_motion(frames: usize, direction: impl Fn(usize) -> Vec3) -> (Array3<f32>, usize) {
        let layout = crate::skeleton::KINECT15.clone();
        let sample = crate::datasets::synthetic::handshake().unwrap();
        let [shoulder, elbow, hand] =
            ["RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_HAND"].map(|n| layout.joint_index(n).unwrap());
        let mut m = Array3::<f32>::zeros((frames, layout.joint_count(), 3));
        for t in 0..frames {
            m.slice_mut(ndarray::s![t, .., ..])
                .assign(&sample.leader.slice(ndarray::s![0, .., ..]));
            let dir = direction(t).normalize();
            let s = joint(&m.view(), t, shoulder);
            for (j, reach) in [(elbow, 0.28f32), (hand, 0.55)] {
                m.slice_mut(ndarray::s![t, j, ..])
                    .assign(&ndarray::arr1(&(s + dir * reach).to_array()));
            }
        }
        (m, shoulder)
    }

    /// The glTF local TRS of a Kinect-15 motion (checked to reproduce the joints in both
    /// forward kinematics), and the angle (degrees) joint `j`'s rotation turns at each step.
    fn rotation_steps(m: &Array3<f32>, j: usize) -> Vec<f32> {
        let layout = crate::skeleton::KINECT15.clone();
        let rest = rest_pose(&layout, m.view()).unwrap();
        let trs = local_trs(&layout, &rest, m.view(), FPS).unwrap();
        let fk = forward_kinematics(&layout, &rest, &trs).unwrap();
        assert!(max_distance(fk.view(), m.view()) < 1e-5);
        let basis = pose_basis(&layout, &rest, m.view(), FPS).unwrap();
        let blender = blender_forward_kinematics(&layout, &rest, &basis).unwrap();
        assert!(max_distance(blender.view(), m.view()) < 1e-5);
        let q = |t: usize| {
            let r = trs.rotation.slice(ndarray::s![t, j, ..]);
            Quat::from_xyzw(r[0], r[1], r[2], r[3])
        };
        (1..m.shape()[0])
            .map(|t| q(t).angle_between(q(t - 1)).to_degrees())
            .collect()
    }

    /// An arm swung round in a full vertical circle, 4° a frame, from hanging down (its
    /// rest direction) through straight up: there the minimal swing from the rest direction
    /// flips about the arm within a frame. The rig's rotations must follow the joints at
    /// about their own pace instead, and still reproduce them exactly.
    #[test]
    fn an_arm_swung_overhead_turns_smoothly() {
        // Slightly off the body's plane, as a real arm is: exactly in it, the swing's axis
        // would be defined everywhere.
        let (m, shoulder) = right_arm_motion(90, |t| {
            let a = (t as f32 * 4.0).to_radians();
            Vec3::new(0.1, a.sin(), -a.cos())
        });
        let worst = rotation_steps(&m, shoulder)
            .into_iter()
            .fold(0.0f32, f32::max);
        // The arm moves 4° a frame; the kept twist unwinds at 3° a frame at most.
        assert!(worst < 10.0, "the shoulder turns {worst}° in one frame");
    }

    /// An arm raised overhead from hanging down and held there, wandering 5° round the
    /// vertical (0.8° a frame): near the opposite of its rest direction the minimal swing
    /// turns fast about the arm, and the rotation must not spin with it.
    #[test]
    fn an_arm_held_overhead_does_not_spin() {
        let raise = 45;
        let (m, shoulder) = right_arm_motion(raise + 120, |t| {
            if t < raise {
                let a = (t as f32 * 180.0 / raise as f32).to_radians();
                Vec3::new(0.1, a.sin(), -a.cos())
            } else {
                let w = ((t - raise) as f32 * 9.0).to_radians();
                let tilt = 5f32.to_radians().tan();
                Vec3::new(tilt * w.cos(), tilt * w.sin(), 1.0)
            }
        });
        let held = &rotation_steps(&m, shoulder)[raise..];
        let mean = held.iter().sum::<f32>() / held.len() as f32;
        let worst = held.iter().copied().fold(0.0f32, f32::max);
        assert!(
            mean < 1.5 && worst < 5.0,
            "held overhead, the shoulder turns {mean}° a frame on average, {worst}° at most"
        );
    }

    /// The arm of [`an_arm_swung_overhead_turns_smoothly`] swung round once in 6 s and then
    /// held hanging for 4 s, captured at 15 and at 60 fps: the twist the flip leaves must
    /// unwind in the same time at both rates, so that both rig to the same rotations.
    #[test]
    fn a_motion_rigs_alike_at_any_frame_rate() {
        let direction = |seconds: f32| {
            let a = (seconds.min(6.0) * 60.0).to_radians();
            Vec3::new(0.1, a.sin(), -a.cos())
        };
        let shoulder_rotations = |fps: f32| {
            let frames = (10.0 * fps) as usize + 1;
            let (m, shoulder) = right_arm_motion(frames, |t| direction(t as f32 / fps));
            let layout = crate::skeleton::KINECT15.clone();
            let rest = rest_pose(&layout, m.view()).unwrap();
            let trs = local_trs(&layout, &rest, m.view(), fps).unwrap();
            (0..frames)
                .map(|t| {
                    let r = trs.rotation.slice(ndarray::s![t, shoulder, ..]);
                    Quat::from_xyzw(r[0], r[1], r[2], r[3])
                })
                .collect::<Vec<_>>()
        };
        let (slow, fast) = (shoulder_rotations(15.0), shoulder_rotations(60.0));
        let worst = slow
            .iter()
            .enumerate()
            .map(|(t, q)| q.angle_between(fast[4 * t]).to_degrees())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 5.0,
            "15 and 60 fps rig {worst}° apart at the same time"
        );
    }

    #[test]
    fn long_motions_use_threads_and_stay_exact_and_continuous() {
        let layout = LayoutId::Kinect15.layout();
        let frames = 3 * FRAMES_PER_THREAD + 17;
        let motion = random_motion(layout, frames, 42);
        let rest = rest_pose(layout, motion.view()).unwrap();
        let trs = local_trs(layout, &rest, motion.view(), FPS).unwrap();
        let fk = forward_kinematics(layout, &rest, &trs).unwrap();
        assert!(max_distance(fk.view(), motion.view()) < 1e-5);
        let basis = pose_basis(layout, &rest, motion.view(), FPS).unwrap();
        let bfk = blender_forward_kinematics(layout, &rest, &basis).unwrap();
        assert!(max_distance(bfk.view(), motion.view()) < 1e-5);
        for rot in [&trs.rotation, &basis.rotation] {
            for t in 1..frames {
                for j in 0..layout.joint_count() {
                    let dot: f32 = (0..4).map(|k| rot[[t, j, k]] * rot[[t - 1, j, k]]).sum();
                    assert!(dot >= 0.0, "sign flip at frame {t}, joint {j}");
                }
            }
        }
    }

    #[test]
    fn bones_point_at_their_first_child() {
        let layout = LayoutId::Kinect15.layout();
        let motion = random_motion(layout, 50, 3);
        let rest = rest_pose(layout, motion.view()).unwrap();
        let p = pose(layout, &rest, motion.view(), FPS).unwrap();
        for t in 0..50 {
            for j in 0..layout.joint_count() {
                let dir = p.world(t, j) * rest.directions[j];
                match rest.first_child[j] {
                    Some(c) => {
                        let v =
                            (joint(&motion.view(), t, c) - joint(&motion.view(), t, j)).normalize();
                        assert!(dir.dot(v) > 1.0 - 1e-5, "bone {j} frame {t}");
                    }
                    None => {
                        let parent = rest.parents[j].unwrap();
                        assert!((p.world(t, j).dot(p.world(t, parent)).abs() - 1.0).abs() < 1e-6);
                    }
                }
            }
        }
    }

    #[test]
    fn rest_pose_of_a_static_motion_is_identity() {
        let layout = LayoutId::Chi3d.layout();
        let one = random_motion(layout, 1, 5);
        let motion =
            ndarray::concatenate(ndarray::Axis(0), &[one.view(), one.view(), one.view()]).unwrap();
        let rest = rest_pose(layout, motion.view()).unwrap();
        // Heads equal the (constant) joints; every rotation is the identity.
        for j in 0..layout.joint_count() {
            assert!((rest.heads[j] - joint(&one.view(), 0, j)).length() < 1e-5);
        }
        let trs = local_trs(layout, &rest, motion.view(), FPS).unwrap();
        for q in trs
            .rotation
            .outer_iter()
            .flat_map(|f| f.outer_iter().map(|r| r[3]).collect::<Vec<_>>())
        {
            assert!((q.abs() - 1.0).abs() < 1e-5);
        }
        let basis = pose_basis(layout, &rest, motion.view(), FPS).unwrap();
        assert!(basis.location.iter().all(|v| v.abs() < 1e-5));
    }

    #[test]
    fn blender_matrix_is_orthonormal_with_y_along_bone() {
        let mut rng = Rng(11);
        let mut dirs: Vec<Vec3> = (0..1000).map(|_| rng.unit()).collect();
        dirs.extend([Vec3::NEG_Y, Vec3::Y, Vec3::new(1e-4, -1.0, 0.0).normalize()]);
        for d in dirs {
            let m = blender_bone_matrix(d);
            // Blender snaps directions within 2.5e-4 of -Y onto -Y.
            assert!((m.y_axis - d).length() < 3e-4, "{d}");
            assert!((m * m.transpose() - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-4));
            assert!((m.determinant() - 1.0).abs() < 1e-4);
        }
    }

    #[test]
    fn degenerate_bones_do_not_break_fk() {
        let layout = LayoutId::Kinect15.layout();
        let mut motion = random_motion(layout, 20, 8);
        // Collapse the left elbow onto the left shoulder in every frame.
        for t in 0..20 {
            for k in 0..3 {
                motion[[t, 4, k]] = motion[[t, 3, k]];
            }
        }
        let rest = rest_pose(layout, motion.view()).unwrap();
        assert!(rest.lengths.iter().all(|&l| l >= MIN_BONE_LENGTH));
        let trs = local_trs(layout, &rest, motion.view(), FPS).unwrap();
        assert!(trs.rotation.iter().all(|v| v.is_finite()));
        let fk = forward_kinematics(layout, &rest, &trs).unwrap();
        assert!(max_distance(fk.view(), motion.view()) < 1e-5);
        let basis = pose_basis(layout, &rest, motion.view(), FPS).unwrap();
        let bfk = blender_forward_kinematics(layout, &rest, &basis).unwrap();
        assert!(max_distance(bfk.view(), motion.view()) < 1e-5);
    }

    #[test]
    fn bad_input_is_an_error() {
        let layout = LayoutId::Kinect15.layout();
        let wrong = Array3::<f32>::zeros((4, 14, 3));
        assert!(rest_pose(layout, wrong.view()).is_err());
        let mut nan = random_motion(layout, 4, 1);
        nan[[2, 3, 1]] = f32::NAN;
        let err = rest_pose(layout, nan.view()).unwrap_err().to_string();
        assert!(err.contains("frame 2"), "{err}");
        let motion = random_motion(layout, 4, 2);
        let rest = rest_pose(layout, motion.view()).unwrap();
        for fps in [0.0, -30.0, f32::NAN, f32::INFINITY] {
            for err in [
                local_trs(layout, &rest, motion.view(), fps).unwrap_err(),
                pose_basis(layout, &rest, motion.view(), fps).unwrap_err(),
            ] {
                assert!(err.to_string().contains("frame rate"), "{err}");
            }
        }
    }
}
