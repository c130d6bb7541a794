//! Per-frame features: normalisation of a two-person window, srRPE distances and buckets
//! (section 3.3 of the paper), resampling, CHI3D height scaling, and the flattened
//! pose + intra-person GLI feature vector of the model's input.
//!
//! Every motion is `[T, J, 3]` f32 in metres, canonical right-handed Z-up frame. The
//! decisions behind each function (units of the srRPE index, which joints define the
//! normalisation frames, how height is measured, rounding) are written down in
//! `docs/features.md`.
//!
//! Nothing here special-cases a layout: the body's right direction always comes from the
//! pelvis chain ([`Layout::hips`]: it runs from the left hip to the right hip), the spine
//! top is the first joint of the left-arm chain ([`Layout::spine_top`]), the head is the
//! first joint of the torso chain ([`Layout::head`]) and the feet are the joints of the two
//! leg chains ([`Layout::leg_joints`]).

use glam::{DMat3, DVec3};
use ndarray::{s, Array2, Array3, ArrayView2, ArrayView3, Axis};
use serde::{Deserialize, Serialize};

use crate::error::{frame_count, Error, Result};
use crate::gli::intra_gli;
use crate::interaction::{check_fps, check_motion, Interaction};
use crate::skeleton::{Layout, CHAINS, INTRA_PAIRS};

/// Shortest admissible length (metres) of an axis that defines a normalisation frame: the
/// leader's (horizontal) hip span, and the distance of the spine top from the hip axis.
/// Real skeletons have about 0.2 m; anything under a millimetre is a degenerate pose.
pub const MIN_AXIS_LENGTH_M: f64 = 1e-3;

/// Height (head to toe, metres) the first subject of every CHI3D pair is scaled to
/// (section 4.1 of the paper).
pub const CHI3D_SUBJECT_HEIGHT_M: f32 = 1.70;

// ---------------------------------------------------------------------------------------
// Normalisation
// ---------------------------------------------------------------------------------------

/// How a two-person window is brought into a canonical frame. Serialised in lowercase:
/// `"firstpersonfacing"`, `"expiperframe"`, `"none"` (snake_case aliases are accepted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Normalisation {
    /// The paper's normalisation (section 4.1): one rigid transform per window, computed
    /// from the leader's first frame. Translation: the leader's hip midpoint moves to
    /// `x = y = 0` (heights are left untouched, so the floor stays at `z = 0`). Rotation:
    /// about the vertical axis only, so that the leader's left→right hip direction,
    /// projected on the ground plane, points along +X and the leader faces +Y.
    #[default]
    #[serde(alias = "first_person_facing")]
    FirstPersonFacing,
    /// Like [`Normalisation::FirstPersonFacing`], one rigid transform per window about the
    /// vertical axis, but fitted on the leader's *mean* pose over the window's frames
    /// instead of its first frame: the mean hip midpoint moves to `x = y = 0`, the mean
    /// left→right hip direction points along +X. Not in the paper: a follower's placement
    /// relative to where the leader is over the whole window varies less than relative to
    /// one frame (docs/model.md, "Normalisation").
    #[serde(alias = "leader_mean_facing")]
    LeaderMeanFacing,
    /// The official ExPI per-frame normalisation (Guo et al. 2022): for every frame, origin
    /// at the leader's hip midpoint, +X toward the right hip, the spine top (ExPI `back`) in
    /// the x–z plane with positive z. Full 3-D rotation, one transform per frame.
    #[serde(alias = "expi_per_frame", alias = "expi")]
    ExpiPerFrame,
    /// Identity: the motion stays in world coordinates.
    None,
}

impl Normalisation {
    pub const ALL: [Normalisation; 4] = [
        Normalisation::FirstPersonFacing,
        Normalisation::LeaderMeanFacing,
        Normalisation::ExpiPerFrame,
        Normalisation::None,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Normalisation::FirstPersonFacing => "firstpersonfacing",
            Normalisation::LeaderMeanFacing => "leadermeanfacing",
            Normalisation::ExpiPerFrame => "expiperframe",
            Normalisation::None => "none",
        }
    }

    /// Parses a mode name (case-insensitive; `-` and `_` are ignored, `expi` is accepted).
    pub fn parse(name: &str) -> Result<Normalisation> {
        let key: String = name
            .chars()
            .filter(|c| *c != '-' && *c != '_')
            .collect::<String>()
            .to_ascii_lowercase();
        match key.as_str() {
            "firstpersonfacing" => Ok(Normalisation::FirstPersonFacing),
            "leadermeanfacing" => Ok(Normalisation::LeaderMeanFacing),
            "expiperframe" | "expi" => Ok(Normalisation::ExpiPerFrame),
            "none" => Ok(Normalisation::None),
            _ => Err(Error::InvalidInput(format!(
                "unknown normalisation '{name}' (expected firstpersonfacing, leadermeanfacing, \
                 expiperframe or none)"
            ))),
        }
    }
}

impl std::fmt::Display for Normalisation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A rigid transform from world to normalised coordinates: `p_norm = R · p_world + t`.
/// `rotation` is row-major and a proper rotation (det = +1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigidTransform {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl RigidTransform {
    pub const IDENTITY: RigidTransform = RigidTransform {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0, 0.0, 0.0],
    };

    /// The transform whose normalised frame has origin `origin` and orthonormal,
    /// right-handed axes `x, y, z` (given in world coordinates).
    fn from_frame(origin: DVec3, x: DVec3, y: DVec3, z: DVec3) -> RigidTransform {
        // Rows of R are the new axes: p_norm = R (p - origin).
        let r = DMat3::from_cols(x, y, z).transpose();
        let t = -(r * origin);
        RigidTransform {
            rotation: [x.to_array(), y.to_array(), z.to_array()],
            translation: t.to_array(),
        }
    }

    fn matrix(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::from(self.rotation[0]),
            DVec3::from(self.rotation[1]),
            DVec3::from(self.rotation[2]),
        )
        .transpose()
    }

    /// World → normalised.
    pub fn apply_point(&self, p: [f64; 3]) -> [f64; 3] {
        (self.matrix() * DVec3::from(p) + DVec3::from(self.translation)).to_array()
    }

    /// Normalised → world (the inverse transform).
    pub fn invert_point(&self, p: [f64; 3]) -> [f64; 3] {
        (self.matrix().transpose() * (DVec3::from(p) - DVec3::from(self.translation))).to_array()
    }

    /// The inverse transform (normalised → world) as a transform.
    pub fn inverse(&self) -> RigidTransform {
        let rt = self.matrix().transpose();
        let t = -(rt * DVec3::from(self.translation));
        let rows = rt.transpose();
        RigidTransform {
            rotation: [
                rows.x_axis.to_array(),
                rows.y_axis.to_array(),
                rows.z_axis.to_array(),
            ],
            translation: t.to_array(),
        }
    }
}

/// The transform(s) of a normalised window. `Global` applies to every frame (any number of
/// frames, so predictions longer than the window can be mapped back too); `PerFrame` has
/// one transform per frame of the window it was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowTransform {
    Global(RigidTransform),
    PerFrame(Vec<RigidTransform>),
}

impl WindowTransform {
    /// The transform of frame `t`.
    pub fn frame(&self, t: usize) -> Result<&RigidTransform> {
        match self {
            WindowTransform::Global(tr) => Ok(tr),
            WindowTransform::PerFrame(v) => v.get(t).ok_or_else(|| {
                Error::Shape(format!(
                    "frame {t} requested from a per-frame normalisation fitted on {} frames",
                    v.len()
                ))
            }),
        }
    }

    fn check_frames(&self, frames: usize) -> Result<()> {
        if let WindowTransform::PerFrame(v) = self {
            if v.len() != frames {
                return Err(Error::Shape(format!(
                    "per-frame normalisation has {} transforms but the motion has {frames} frames",
                    v.len()
                )));
            }
        }
        Ok(())
    }

    fn map(&self, motion: ArrayView3<f32>, inverse: bool) -> Result<Array3<f32>> {
        check_points(motion, "motion")?;
        self.check_frames(motion.shape()[0])?;
        let mut out = Array3::zeros(motion.raw_dim());
        for (t, (src, mut dst)) in motion.outer_iter().zip(out.outer_iter_mut()).enumerate() {
            let tr = self.frame(t)?;
            for (p, mut q) in src.outer_iter().zip(dst.outer_iter_mut()) {
                let v = [p[0] as f64, p[1] as f64, p[2] as f64];
                let w = if inverse {
                    tr.invert_point(v)
                } else {
                    tr.apply_point(v)
                };
                q[0] = w[0] as f32;
                q[1] = w[1] as f32;
                q[2] = w[2] as f32;
            }
        }
        Ok(out)
    }

    /// World → normalised, for any `[T, J, 3]` motion (`T` must match for `PerFrame`).
    pub fn to_normalised(&self, motion: ArrayView3<f32>) -> Result<Array3<f32>> {
        self.map(motion, false)
    }

    /// Normalised → world: maps a prediction made in the normalised frame back.
    pub fn to_world(&self, motion: ArrayView3<f32>) -> Result<Array3<f32>> {
        self.map(motion, true)
    }
}

/// A normalised two-person window and the transform that produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalisedPair {
    pub leader: Array3<f32>,
    pub follower: Array3<f32>,
    pub transform: WindowTransform,
}

fn joint(frame: &ArrayView2<f32>, j: usize) -> DVec3 {
    DVec3::new(
        frame[[j, 0]] as f64,
        frame[[j, 1]] as f64,
        frame[[j, 2]] as f64,
    )
}

/// `(left hip, right hip, spine top)` joint indices of a layout, from its chains.
fn frame_joints(layout: &Layout) -> (usize, usize, usize) {
    let (left, right) = layout.hips();
    (left, right, layout.spine_top())
}

/// `which` names the pose in the error message ("the window's first frame").
fn facing_transform(
    layout: &Layout,
    frame: &ArrayView2<f32>,
    which: &str,
) -> Result<RigidTransform> {
    let (lhip, rhip, _) = frame_joints(layout);
    let (l, r) = (joint(frame, lhip), joint(frame, rhip));
    let across = r - l;
    let horizontal = DVec3::new(across.x, across.y, 0.0);
    let span = horizontal.length();
    if span < MIN_AXIS_LENGTH_M {
        return Err(Error::InvalidInput(format!(
            "cannot normalise: the leader's hips ({} and {}) are {:.2} mm apart on the ground \
             plane in {which} (at least {} mm needed to define a facing direction)",
            layout.joints[lhip],
            layout.joints[rhip],
            span * 1e3,
            MIN_AXIS_LENGTH_M * 1e3
        )));
    }
    let x = horizontal / span;
    let z = DVec3::Z;
    let y = z.cross(x);
    let mid = (l + r) * 0.5;
    let origin = DVec3::new(mid.x, mid.y, 0.0);
    Ok(RigidTransform::from_frame(origin, x, y, z))
}

fn expi_transform(layout: &Layout, frame: &ArrayView2<f32>, t: usize) -> Result<RigidTransform> {
    let (lhip, rhip, top) = frame_joints(layout);
    let (l, r, b) = (joint(frame, lhip), joint(frame, rhip), joint(frame, top));
    let across = r - l;
    let span = across.length();
    if span < MIN_AXIS_LENGTH_M {
        return Err(Error::InvalidInput(format!(
            "cannot normalise frame {t}: the leader's hips ({} and {}) are {:.3} mm apart \
             (at least {} mm needed)",
            layout.joints[lhip],
            layout.joints[rhip],
            span * 1e3,
            MIN_AXIS_LENGTH_M * 1e3
        )));
    }
    let x = across / span;
    let origin = (l + r) * 0.5;
    let up = b - origin;
    let up_perp = up - x * up.dot(x);
    let height = up_perp.length();
    if height < MIN_AXIS_LENGTH_M {
        return Err(Error::InvalidInput(format!(
            "cannot normalise frame {t}: the leader's spine top ({}) lies on the hip axis \
             ({:.3} mm from it, at least {} mm needed)",
            layout.joints[top],
            height * 1e3,
            MIN_AXIS_LENGTH_M * 1e3
        )));
    }
    let z = up_perp / height;
    let y = z.cross(x);
    Ok(RigidTransform::from_frame(origin, x, y, z))
}

/// Fits the normalisation of a window from the leader alone (`[T, J, 3]`, `T >= 1`).
pub fn fit_normalisation(
    layout: &Layout,
    leader: ArrayView3<f32>,
    mode: Normalisation,
) -> Result<WindowTransform> {
    check_motion(leader, layout.joint_count(), "leader")?;
    match mode {
        Normalisation::None => Ok(WindowTransform::Global(RigidTransform::IDENTITY)),
        Normalisation::FirstPersonFacing => Ok(WindowTransform::Global(facing_transform(
            layout,
            &leader.index_axis(Axis(0), 0),
            "the window's first frame",
        )?)),
        Normalisation::LeaderMeanFacing => {
            let mean = leader
                .mean_axis(Axis(0))
                .ok_or_else(|| Error::InvalidInput("cannot normalise an empty window".into()))?;
            Ok(WindowTransform::Global(facing_transform(
                layout,
                &mean.view(),
                "the window's mean pose",
            )?))
        }
        Normalisation::ExpiPerFrame => leader
            .outer_iter()
            .enumerate()
            .map(|(t, frame)| expi_transform(layout, &frame, t))
            .collect::<Result<Vec<_>>>()
            .map(WindowTransform::PerFrame),
    }
}

/// Normalises a two-person window: the transform is fitted on the leader and applied to
/// both people, so their relative placement is preserved. Use
/// [`WindowTransform::to_world`] on the returned transform to map predictions back.
pub fn normalise_pair(
    layout: &Layout,
    leader: ArrayView3<f32>,
    follower: ArrayView3<f32>,
    mode: Normalisation,
) -> Result<NormalisedPair> {
    check_motion(follower, layout.joint_count(), "follower")?;
    if leader.shape()[0] != follower.shape()[0] {
        return Err(Error::Shape(format!(
            "leader has {} frames, follower {}",
            leader.shape()[0],
            follower.shape()[0]
        )));
    }
    let transform = fit_normalisation(layout, leader, mode)?;
    Ok(NormalisedPair {
        leader: transform.to_normalised(leader)?,
        follower: transform.to_normalised(follower)?,
        transform,
    })
}

/// [`normalise_pair`] on a whole [`Interaction`]; returns the normalised interaction (same
/// metadata) and the transform.
pub fn normalise_interaction(
    interaction: &Interaction,
    mode: Normalisation,
) -> Result<(Interaction, WindowTransform)> {
    let pair = normalise_pair(
        interaction.layout(),
        interaction.leader.view(),
        interaction.follower.view(),
        mode,
    )?;
    let out = Interaction::new(
        interaction.layout,
        interaction.fps,
        interaction.action.clone(),
        interaction.source.clone(),
        pair.leader,
        pair.follower,
    )?;
    Ok((out, pair.transform))
}

// ---------------------------------------------------------------------------------------
// srRPE
// ---------------------------------------------------------------------------------------

/// Parameters of the piecewise index function g(x) of eq. 2 (iRPE, Wu et al. 2021).
/// `x` is a distance in **millimetres**: with the paper's values g reaches its maximum
/// `beta = 90` at `gamma = 16000` mm = 16 m, which only makes sense in millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SrRpeParams {
    /// Piecewise point (mm): below it g is the identity.
    pub alpha: f64,
    /// Output range: the largest bucket. Must be a whole number.
    pub beta: f64,
    /// Distance (mm) at which the logarithmic part reaches `beta`.
    pub gamma: f64,
}

impl Default for SrRpeParams {
    fn default() -> Self {
        SrRpeParams {
            alpha: 0.001,
            beta: 90.0,
            gamma: 16000.0,
        }
    }
}

impl SrRpeParams {
    /// Checks `0 < alpha < beta`, `alpha < gamma`, `beta` a whole number, all finite.
    pub fn validate(&self) -> Result<()> {
        let SrRpeParams { alpha, beta, gamma } = *self;
        if !(alpha.is_finite() && beta.is_finite() && gamma.is_finite()) {
            return Err(Error::InvalidInput(format!(
                "srRPE parameters must be finite, got alpha={alpha}, beta={beta}, gamma={gamma}"
            )));
        }
        if alpha <= 0.0 || gamma <= alpha || beta <= alpha {
            return Err(Error::InvalidInput(format!(
                "srRPE parameters need 0 < alpha < beta and alpha < gamma, got alpha={alpha}, \
                 beta={beta}, gamma={gamma}"
            )));
        }
        if beta.fract() != 0.0 || beta > 1e6 {
            return Err(Error::InvalidInput(format!(
                "srRPE beta is the largest bucket and must be a whole number (at most 1e6), got {beta}"
            )));
        }
        Ok(())
    }
}

/// The continuous piecewise index function g(x) of eq. 2 (before rounding), `x` in mm.
/// For `|x| <= alpha` it returns `x` (iRPE's code; the paper's `|x|` is the same for the
/// non-negative distances used here).
pub fn piecewise_index(x: f64, params: &SrRpeParams) -> f64 {
    let SrRpeParams { alpha, beta, gamma } = *params;
    let a = x.abs();
    if a <= alpha {
        x
    } else {
        x.signum() * beta.min(alpha + (a / alpha).ln() / (gamma / alpha).ln() * (beta - alpha))
    }
}

/// Eq. 2 with its constants hoisted: one logarithm per value.
#[derive(Debug, Clone, Copy)]
struct Bucketer {
    alpha: f64,
    beta: f64,
    ln_alpha: f64,
    /// `(beta - alpha) / ln(gamma / alpha)`.
    slope: f64,
}

impl Bucketer {
    fn new(p: &SrRpeParams) -> Bucketer {
        Bucketer {
            alpha: p.alpha,
            beta: p.beta,
            ln_alpha: p.alpha.ln(),
            slope: (p.beta - p.alpha) / (p.gamma / p.alpha).ln(),
        }
    }

    fn bucket(&self, distance_m: f32) -> i64 {
        let x = distance_m as f64 * 1000.0;
        let a = x.abs();
        let v = if a <= self.alpha {
            x.round_ties_even()
        } else {
            let g = self.alpha + (a.ln() - self.ln_alpha) * self.slope;
            x.signum() * g.round_ties_even().min(self.beta)
        };
        v as i64
    }
}

/// The integer srRPE bucket of a distance given in **metres**: `x = 1000 · distance`, then
/// as iRPE: `round(x)` inside the linear part, `sign(x) · min(round(g(x)), beta)` outside.
/// Rounding is half-to-even, as `torch.round`. Parameters are assumed valid
/// (see [`SrRpeParams::validate`]) and the distance finite.
pub fn srrpe_bucket(distance_m: f32, params: &SrRpeParams) -> i64 {
    Bucketer::new(params).bucket(distance_m)
}

/// Number of distinct buckets for non-negative distances: `0..=beta`, i.e. `beta + 1`
/// (91 with the paper's values). The size of the model's srRPE lookup tables.
pub fn bucket_count(params: &SrRpeParams) -> Result<usize> {
    params.validate()?;
    Ok(params.beta as usize + 1)
}

/// Smallest joint–joint distance between two joint sets of (possibly different) frames.
fn min_joint_distance(
    fa: &ArrayView2<f32>,
    ca: &[usize],
    fb: &ArrayView2<f32>,
    cb: &[usize],
) -> f32 {
    let mut best = f32::INFINITY;
    for &i in ca {
        let (ax, ay, az) = (fa[[i, 0]], fa[[i, 1]], fa[[i, 2]]);
        for &j in cb {
            let dx = ax - fb[[j, 0]];
            let dy = ay - fb[[j, 1]];
            let dz = az - fb[[j, 2]];
            best = best.min(dx * dx + dy * dy + dz * dz);
        }
    }
    best.sqrt()
}

/// The srRPE distances: per frame and intra-person chain pair, the minimum joint–joint
/// distance (metres) between the two chains, `[T, 15]` in [`crate::skeleton::INTRA_PAIR_INDEX`]
/// order. Chains that share a joint (e.g. both arms start at the spine top) have distance 0,
/// as the paper's definition implies.
pub fn min_chain_distances(layout: &Layout, motion: ArrayView3<f32>) -> Result<Array2<f32>> {
    check_motion(motion, layout.joint_count(), "motion")?;
    let mut out = Array2::zeros((motion.shape()[0], INTRA_PAIRS));
    for (frame, mut row) in motion.outer_iter().zip(out.outer_iter_mut()) {
        for (k, (ca, cb)) in layout.intra_pairs().enumerate() {
            row[k] = min_joint_distance(&frame, ca, &frame, cb);
        }
    }
    Ok(out)
}

/// Cross-person variant: `[T, 6, 6]`, entry `[t, i, j]` is the minimum distance (metres)
/// between chain `i` of `a` and chain `j` of `b` (same indexing as `gli::cross_gli`).
pub fn cross_min_distances(
    layout: &Layout,
    a: ArrayView3<f32>,
    b: ArrayView3<f32>,
) -> Result<Array3<f32>> {
    check_motion(a, layout.joint_count(), "first person")?;
    check_motion(b, layout.joint_count(), "second person")?;
    if a.shape()[0] != b.shape()[0] {
        return Err(Error::Shape(format!(
            "the two people have {} and {} frames",
            a.shape()[0],
            b.shape()[0]
        )));
    }
    let mut out = Array3::zeros((a.shape()[0], CHAINS, CHAINS));
    for ((fa, fb), mut m) in a.outer_iter().zip(b.outer_iter()).zip(out.outer_iter_mut()) {
        for (i, ci) in layout.chains.iter().enumerate() {
            for (j, cj) in layout.chains.iter().enumerate() {
                m[[i, j]] = min_joint_distance(&fa, ci, &fb, cj);
            }
        }
    }
    Ok(out)
}

/// srRPE buckets of a motion: [`min_chain_distances`] mapped through [`srrpe_bucket`],
/// `[T, 15]` with values in `0..=beta`.
pub fn srrpe_buckets(
    layout: &Layout,
    motion: ArrayView3<f32>,
    params: &SrRpeParams,
) -> Result<Array2<i64>> {
    params.validate()?;
    let d = min_chain_distances(layout, motion)?;
    let bucketer = Bucketer::new(params);
    Ok(d.mapv(|x| bucketer.bucket(x)))
}

// ---------------------------------------------------------------------------------------
// Resampling and scaling
// ---------------------------------------------------------------------------------------

/// Checks `[T >= 1, J >= 1, 3]` and finiteness without a layout.
fn check_points(motion: ArrayView3<f32>, what: &str) -> Result<()> {
    let joints = motion.shape()[1];
    if joints == 0 {
        return Err(Error::Shape(format!(
            "{what} must be [T>=1, J>=1, 3], got {:?}",
            motion.shape()
        )));
    }
    check_motion(motion, joints, what)
}

/// A resampling may make at most this many times the input's frames. Upsampling is for
/// matching a model's or a scene's rate (15 → 30, 25 → 120 fps: a few times); a hundredfold
/// is already beyond any such use, and more is a typo or a unit mistake (1e9 fps, or a file
/// at 1e-7 fps) whose output would exhaust memory. An allocation failure aborts the
/// process (Blender with it), which no error handling can catch, so it is refused here.
pub const MAX_UPSAMPLING: f64 = 100.0;

/// A resampling that makes more frames than it was given may produce at most this many
/// values of `[T, J]` (frame-joints) per person: 10 M frame-joints are 120 MB of `f32`,
/// hours of motion at any capture rate, well within memory even with the caller's copies.
/// A resampling that does not add frames costs no more than its input already does, so
/// this applies only when frames are added.
pub const MAX_RESAMPLED_FRAME_JOINTS: f64 = 1e7;

/// Frame rates that agree to this relative tolerance are one rate for [`resample`]: the
/// rounding of a written frame time (`0.033333` s is 30.0003 fps) or of `f32`, not a
/// different capture rate.
pub const RATE_TOLERANCE: f64 = 1e-4;

/// The frame count [`resample`] gives for `frames` input frames: the output covers the
/// input's time span, `floor((T − 1) · to_fps / from_fps) + 1` frames (`f64`, so that an
/// absurd count does not overflow before it can be refused). An output frame that falls
/// past the input's last frame by no more than [`RATE_TOLERANCE`] of the span (at most 0.05
/// of a frame) is kept as the last frame: rates that differ by rounding keep every frame.
fn resampled_frames(frames: usize, ratio: f64) -> f64 {
    let span = (frames - 1) as f64 / ratio;
    (span + (span * RATE_TOLERANCE).min(0.05) + 1e-9).floor() + 1.0
}

/// The fewest input frames that [`resampled_frames`] turns into 2 at `ratio` (input frames
/// per output frame): about `ratio + 1`, found exactly around that estimate so the message
/// agrees with the rounding tolerance. As f64, so an absurd ratio cannot overflow.
fn frames_for_two(ratio: f64) -> f64 {
    let mut t = (ratio.ceil() + 1.0).max(2.0);
    if t > 1e15 {
        return t;
    }
    while t > 2.0 && resampled_frames(t as usize - 1, ratio) >= 2.0 {
        t -= 1.0;
    }
    while resampled_frames(t as usize, ratio) < 2.0 {
        t += 1.0;
    }
    t
}

/// Resamples a `[T, J, 3]` motion from `from_fps` to `to_fps`. When `from_fps / to_fps` is
/// a whole number `n` (CHI3D 50 → 25: n = 2) this is exact decimation: frames `0, n, 2n, …`.
/// Otherwise output frame `k` is at time `k / to_fps` and is linearly interpolated between
/// the two neighbouring input frames. The output covers the input's time span:
/// `floor((T − 1) · to_fps / from_fps) + 1` frames. Rates within [`RATE_TOLERANCE`] of each
/// other or of a whole ratio count as that ratio (30.0003 → 30 fps keeps every frame as it
/// is; 30.0003 → 15 decimates), and the count tolerates the same rounding.
///
/// Refused with [`Error::Resample`]: a motion of 2 or more frames that would keep fewer than
/// 2 (no motion left), and an upsampling to more than [`MAX_UPSAMPLING`] times the frames or
/// more than [`MAX_RESAMPLED_FRAME_JOINTS`] frame-joints.
pub fn resample(motion: ArrayView3<f32>, from_fps: f32, to_fps: f32) -> Result<Array3<f32>> {
    check_points(motion, "motion")?;
    check_fps(from_fps, "source")?;
    check_fps(to_fps, "target")?;
    let (frames, joints) = (motion.shape()[0], motion.shape()[1]);
    let ratio = from_fps as f64 / to_fps as f64;
    // A ratio within the rounding tolerance of a whole number n is n: exact decimation (or,
    // for n = 1, the motion as it is).
    let step = ratio.round();
    let ratio = if step >= 1.0 && (ratio - step).abs() <= RATE_TOLERANCE * ratio {
        step
    } else {
        ratio
    };
    let out_frames = resampled_frames(frames, ratio);
    let refuse = |reason: String| Error::Resample {
        frames,
        from_fps,
        to_fps,
        resulting: out_frames,
        reason,
    };
    if frames >= 2 && out_frames < 2.0 {
        // Said as the clip length it takes, not as a rate to choose: the Blender panel
        // passes the scene's rate and `predict` the model's, so only the clip can change.
        return Err(refuse(format!(
            "fewer than 2 frames, so no motion would be left (at {from_fps} fps the clip \
             needs at least {} frames)",
            frame_count(frames_for_two(ratio))
        )));
    }
    if out_frames > frames as f64 {
        if out_frames > MAX_UPSAMPLING * frames as f64 {
            return Err(refuse(format!(
                "more than {MAX_UPSAMPLING}× the input's frames (at most {:.0}; choose a lower \
                 target rate or check the source rate)",
                MAX_UPSAMPLING * frames as f64
            )));
        }
        if out_frames * joints as f64 > MAX_RESAMPLED_FRAME_JOINTS {
            return Err(refuse(format!(
                "with {joints} joints that is more than {MAX_RESAMPLED_FRAME_JOINTS:e} \
                 frame-joints, too large to hold in memory safely (resample a shorter part)"
            )));
        }
    }
    if ratio == step {
        return Ok(motion.slice(s![..;step as usize, .., ..]).to_owned());
    }
    // Within the bounds above, so the cast is exact and the allocation reasonable.
    let out_frames = out_frames as usize;
    let last = (frames - 1) as f64;
    let mut out = Array3::zeros((out_frames, joints, 3));
    for k in 0..out_frames {
        let pos = (k as f64 * ratio).min(last);
        let i0 = pos.floor() as usize;
        let w = (pos - i0 as f64) as f32;
        let i1 = (i0 + 1).min(frames - 1);
        for j in 0..joints {
            for c in 0..3 {
                let a = motion[[i0, j, c]];
                let b = motion[[i1, j, c]];
                out[[k, j, c]] = a + (b - a) * w;
            }
        }
    }
    Ok(out)
}

/// [`resample`] applied to both people of an interaction; the result has `fps = to_fps`.
pub fn resample_interaction(interaction: &Interaction, to_fps: f32) -> Result<Interaction> {
    let leader = resample(interaction.leader.view(), interaction.fps, to_fps)?;
    let follower = resample(interaction.follower.view(), interaction.fps, to_fps)?;
    Interaction::new(
        interaction.layout,
        to_fps,
        interaction.action.clone(),
        interaction.source.clone(),
        leader,
        follower,
    )
}

/// Standing height of a person (metres): the maximum over frames of the head joint's
/// height (first joint of the torso chain) above the lowest joint of the two leg chains in
/// the same frame ([`crate::body::upright_height`], where the definition and the reasons
/// for it live). Using only the head (not the hands) keeps raised arms from inflating it;
/// taking the maximum over frames picks the most upright moment, so bending, crouching or
/// kicking in part of the sequence does not shrink it.
pub fn measured_height(layout: &Layout, motion: ArrayView3<f32>) -> Result<f32> {
    crate::body::upright_height(layout, motion)
}

/// Factor that scales `motion` so that its [`measured_height`] becomes `target_m`. A
/// measured height under 1 cm (e.g. a person who is upside down in every frame, or data in
/// the wrong unit) is an error.
pub fn height_scale_factor(layout: &Layout, motion: ArrayView3<f32>, target_m: f32) -> Result<f32> {
    if !(target_m.is_finite() && target_m > 0.0) {
        return Err(Error::InvalidInput(format!(
            "target height must be positive and finite, got {target_m}"
        )));
    }
    let h = measured_height(layout, motion)?;
    if h < 0.01 {
        return Err(Error::InvalidInput(format!(
            "cannot scale: measured head-to-toe height is {h:.4} m (head joint '{}' never \
             more than 1 cm above the feet)",
            layout.joints[layout.head()]
        )));
    }
    Ok(target_m / h)
}

/// Scales both people of an interaction about the world origin so that the leader (the
/// first subject of the pair) is `target_m` tall ([`measured_height`]). Returns the scaled
/// interaction and the factor. Scaling about the origin commutes with the normalisations
/// above, so it may be applied before or after them.
pub fn scale_interaction(interaction: &Interaction, target_m: f32) -> Result<(Interaction, f32)> {
    let factor = height_scale_factor(interaction.layout(), interaction.leader.view(), target_m)?;
    let out = Interaction::new(
        interaction.layout,
        interaction.fps,
        interaction.action.clone(),
        interaction.source.clone(),
        interaction.leader.mapv(|v| v * factor),
        interaction.follower.mapv(|v| v * factor),
    )?;
    Ok((out, factor))
}

// ---------------------------------------------------------------------------------------
// Model input
// ---------------------------------------------------------------------------------------

/// Width of [`frame_features`]: `J · 3 + 15` (ExPI: 54 + 15 = 69, CHI3D: 72, Kinect-15: 60).
pub fn frame_feature_dim(layout: &Layout) -> usize {
    layout.joint_count() * 3 + INTRA_PAIRS
}

/// Per-frame input features of the model: `[T, J·3 + 15]`, the flattened pose (joint-major,
/// `x, y, z` per joint, as given — normalise first) followed by the 15 intra-person GLIs in
/// [`crate::skeleton::INTRA_PAIR_INDEX`] order.
pub fn frame_features(layout: &Layout, motion: ArrayView3<f32>) -> Result<Array2<f32>> {
    check_motion(motion, layout.joint_count(), "motion")?;
    let frames = motion.shape()[0];
    let pose_dim = layout.joint_count() * 3;
    let gli = intra_gli(layout, motion)?;
    let mut out = Array2::zeros((frames, pose_dim + INTRA_PAIRS));
    for (t, frame) in motion.outer_iter().enumerate() {
        for (k, v) in frame.iter().enumerate() {
            out[[t, k]] = *v;
        }
    }
    out.slice_mut(s![.., pose_dim..]).assign(&gli);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clip too short for the rate says how long it must be (the rate is the scene's or
    /// the model's, which the user of the Blender panel or `predict` cannot choose).
    #[test]
    fn a_too_short_clip_is_told_how_many_frames_it_needs() {
        let clip = |t: usize| Array3::<f32>::zeros((t, 2, 3));
        // 120 → 15 fps: 8 input frames per output frame, so 9 give two.
        let err = resample(clip(5).view(), 120.0, 15.0)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("at 120 fps the clip needs at least 9 frames"),
            "{err}"
        );
        assert!(!err.contains("target rate"), "{err}");
        assert!(resample(clip(8).view(), 120.0, 15.0).is_err());
        assert_eq!(resample(clip(9).view(), 120.0, 15.0).unwrap().shape()[0], 2);
        // A ratio that is not whole: 25 → 15 fps, 1.67 frames per output frame, so 3.
        let err = resample(clip(2).view(), 25.0, 15.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("at least 3 frames"), "{err}");
        assert_eq!(resample(clip(3).view(), 25.0, 15.0).unwrap().shape()[0], 2);
    }
}
