//! The paper's metrics (section 4.3): JME (plain MPJPE), AME (MPJPE after the best rigid
//! alignment per frame), their values at the evaluation horizons, and AIF (average number of
//! cross-person chain pairs per frame whose GLI jumps by more than 0.5 in the prediction but
//! not in the ground truth), with the per-frame, per-pair flags and a ground-truth-free
//! variant. Errors are in the unit of the input (metres throughout the project). The
//! decisions (horizon frame, denominators, pooling) are in `docs/metrics.md`.

use std::collections::BTreeMap;

use ndarray::{Array1, Array2, Array3, ArrayView2, ArrayView3};
use num_traits::Float;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::features::RigidTransform;
use crate::gli::cross_gli;
use crate::interaction::check_motion;
use crate::skeleton::{Layout, CHAINS};

/// Evaluation horizons in seconds (Tables 1, 2, 4 and 6 of the paper).
pub const HORIZONS_S: [f32; 10] = [0.2, 0.6, 1.0, 1.4, 2.0, 2.4, 2.8, 3.2, 3.6, 4.0];

/// GLI jump above which a chain pair counts as interpenetrating (section 4.3).
pub const DEFAULT_AIF_THRESHOLD: f32 = 0.5;

fn check_pair(pred: ArrayView3<f32>, gt: ArrayView3<f32>) -> Result<()> {
    if pred.shape() != gt.shape() {
        return Err(Error::Shape(format!(
            "prediction is {:?} but ground truth is {:?}",
            pred.shape(),
            gt.shape()
        )));
    }
    let joints = gt.shape()[1];
    if joints == 0 {
        return Err(Error::Shape(format!(
            "motions must be [T>=1, J>=1, 3], got {:?}",
            gt.shape()
        )));
    }
    check_motion(pred, joints, "prediction")?;
    check_motion(gt, joints, "ground truth")
}

fn frame_mpjpe(p: &ArrayView2<f32>, g: &ArrayView2<f32>) -> f64 {
    let mut total = 0.0f64;
    for (a, b) in p.outer_iter().zip(g.outer_iter()) {
        let dx = a[0] as f64 - b[0] as f64;
        let dy = a[1] as f64 - b[1] as f64;
        let dz = a[2] as f64 - b[2] as f64;
        total += (dx * dx + dy * dy + dz * dz).sqrt();
    }
    total / p.shape()[0] as f64
}

/// JME: plain MPJPE per frame (mean over joints of the Euclidean joint error), `[T]`.
pub fn mpjpe_per_frame(pred: ArrayView3<f32>, gt: ArrayView3<f32>) -> Result<Array1<f32>> {
    check_pair(pred, gt)?;
    Ok(pred
        .outer_iter()
        .zip(gt.outer_iter())
        .map(|(p, g)| frame_mpjpe(&p, &g) as f32)
        .collect())
}

/// Eigenvector of the largest eigenvalue of a symmetric 4 × 4 matrix (cyclic Jacobi).
fn max_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum();
    for _sweep in 0..100 {
        let off: f64 = (0..4)
            .flat_map(|p| (p + 1..4).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        if off <= 1e-30 * scale || off == 0.0 {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
                let (rp, rq) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * rp[k] - s * rq[k]);
                a[q] = std::array::from_fn(|k| s * rp[k] + c * rq[k]);
                for row in v.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
            }
        }
    }
    let best = (0..4)
        .max_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))
        .unwrap_or(0);
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

/// The proper rigid transform (rotation + translation, no scale, no reflection) that best
/// maps `source` onto `target` in the least-squares sense, both `[J, 3]` with corresponding
/// rows. Horn's closed-form quaternion method (1987): the rotation is the unit quaternion
/// of the largest eigenvalue of a symmetric 4 × 4 matrix, which is always a proper rotation.
/// Computed in f64.
pub fn best_rigid_transform(
    source: ArrayView2<f32>,
    target: ArrayView2<f32>,
) -> Result<RigidTransform> {
    if source.shape() != target.shape() || source.shape()[1] != 3 || source.shape()[0] == 0 {
        return Err(Error::Shape(format!(
            "rigid alignment needs two [J>=1, 3] point sets of the same shape, got {:?} and {:?}",
            source.shape(),
            target.shape()
        )));
    }
    if source.iter().chain(target.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFinite("rigid alignment input".into()));
    }
    let n = source.shape()[0] as f64;
    let mut cs = [0.0f64; 3];
    let mut ct = [0.0f64; 3];
    for (a, b) in source.outer_iter().zip(target.outer_iter()) {
        for c in 0..3 {
            cs[c] += a[c] as f64;
            ct[c] += b[c] as f64;
        }
    }
    for c in 0..3 {
        cs[c] /= n;
        ct[c] /= n;
    }
    // s[a][b] = Σ source'_a · target'_b (centred).
    let mut s = [[0.0f64; 3]; 3];
    for (a, b) in source.outer_iter().zip(target.outer_iter()) {
        let p = [
            a[0] as f64 - cs[0],
            a[1] as f64 - cs[1],
            a[2] as f64 - cs[2],
        ];
        let q = [
            b[0] as f64 - ct[0],
            b[1] as f64 - ct[1],
            b[2] as f64 - ct[2],
        ];
        for (row, pi) in s.iter_mut().zip(p) {
            for (cell, qj) in row.iter_mut().zip(q) {
                *cell += pi * qj;
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let nmat = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = max_eigenvector(nmat);
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let [w, x, y, z] = if norm > 0.0 {
        [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let mut t = ct;
    for (ti, row) in t.iter_mut().zip(r.iter()) {
        *ti -= row[0] * cs[0] + row[1] * cs[1] + row[2] * cs[2];
    }
    Ok(RigidTransform {
        rotation: r,
        translation: t,
    })
}

/// The Procrustes mean of poses `frames[k] [J, 3]`: the pose that the poses, each rigidly
/// aligned onto it ([`best_rigid_transform`]), average to — found by `iterations` rounds
/// of align-then-average from the plain mean — placed (rigidly) where the plain mean
/// stands. A plain average of poses seen from different angles blurs them; this one keeps
/// the shape. It minimises the mean *squared* joint distance after alignment; AME averages
/// the plain distance, which [`procrustes_median`] minimises.
pub fn procrustes_mean(frames: &[ArrayView2<f32>], iterations: usize) -> Result<Array2<f32>> {
    procrustes_centre(frames, iterations, "Procrustes mean", &|aligned, _| {
        let mut sum = Array2::<f64>::zeros(aligned[0].raw_dim());
        for p in aligned {
            sum += &p.mapv(f64::from);
        }
        (sum / aligned.len() as f64).mapv(|v| v as f32)
    })
}

/// Weiszfeld steps per joint in each round of [`procrustes_median`]; the rounds continue
/// from where the last one stopped, so a few suffice.
const WEISZFELD_STEPS: usize = 5;

/// Distances below this (metres, or the poses' unit) count as this much in a Weiszfeld
/// step, so that a point on the median does not divide by zero.
const WEISZFELD_FLOOR: f64 = 1e-6;

/// The Procrustes median of poses `frames[k] [J, 3]`: like [`procrustes_mean`], but each
/// round moves every joint to the geometric median of the aligned poses' joints (Weiszfeld
/// steps) instead of their average. It approximates the single pose of least mean joint
/// distance after rigid alignment — what AME measures — and, unlike the mean, is not
/// pulled by a few frames far from the rest (tracking glitches, a limb flung out).
pub fn procrustes_median(frames: &[ArrayView2<f32>], iterations: usize) -> Result<Array2<f32>> {
    procrustes_centre(frames, iterations, "Procrustes median", &joint_medians)
}

/// Every joint of `current` moved [`WEISZFELD_STEPS`] Weiszfeld steps towards the geometric
/// median of that joint in the `aligned` poses.
fn joint_medians(aligned: &[Array2<f32>], current: &Array2<f32>) -> Array2<f32> {
    let mut out = current.mapv(f64::from);
    for (j, mut centre) in out.outer_iter_mut().enumerate() {
        for _ in 0..WEISZFELD_STEPS {
            let (mut weighted, mut weights) = ([0.0f64; 3], 0.0f64);
            for p in aligned {
                let point = [p[[j, 0]] as f64, p[[j, 1]] as f64, p[[j, 2]] as f64];
                let distance = (0..3)
                    .map(|k| (point[k] - centre[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    .max(WEISZFELD_FLOOR);
                for k in 0..3 {
                    weighted[k] += point[k] / distance;
                }
                weights += 1.0 / distance;
            }
            for k in 0..3 {
                centre[k] = weighted[k] / weights;
            }
        }
    }
    out.mapv(|v| v as f32)
}

/// How a round of [`procrustes_centre`] combines the aligned poses, given the current
/// shape, into the next shape.
type Combine<'a> = &'a dyn Fn(&[Array2<f32>], &Array2<f32>) -> Array2<f32>;

/// Rounds of align-onto-the-shape, then `combine` the aligned poses (given the current
/// shape as a starting point) into the next shape, from the plain mean; the result is
/// placed where the plain mean stands.
fn procrustes_centre(
    frames: &[ArrayView2<f32>],
    iterations: usize,
    what: &str,
    combine: Combine,
) -> Result<Array2<f32>> {
    let Some(first) = frames.first() else {
        return Err(Error::Shape(format!("the {what} needs at least one pose")));
    };
    if first.ncols() != 3 || frames.iter().any(|f| f.shape() != first.shape()) {
        return Err(Error::Shape(format!(
            "the {what} needs poses of one shape [J, 3], the first is {:?}",
            first.shape()
        )));
    }
    let mut placed = Array2::<f64>::zeros(first.raw_dim());
    for f in frames {
        placed += &f.mapv(f64::from);
    }
    let placed = (placed / frames.len() as f64).mapv(|v| v as f32);
    let mut shape = placed.clone();
    for _ in 0..iterations {
        let aligned = frames
            .iter()
            .map(|f| rigidly_aligned(f.view(), shape.view()))
            .collect::<Result<Vec<_>>>()?;
        shape = combine(&aligned, &shape);
    }
    rigidly_aligned(shape.view(), placed.view())
}

/// `source` moved by the rigid transform that best maps it onto `target`.
pub fn rigidly_aligned(source: ArrayView2<f32>, target: ArrayView2<f32>) -> Result<Array2<f32>> {
    let tr = best_rigid_transform(source, target)?;
    let mut out = source.to_owned();
    for mut row in out.outer_iter_mut() {
        let p = tr.apply_point([row[0] as f64, row[1] as f64, row[2] as f64]);
        for (dst, v) in row.iter_mut().zip(p) {
            *dst = v as f32;
        }
    }
    Ok(out)
}

fn frame_ame(p: &ArrayView2<f32>, g: &ArrayView2<f32>) -> Result<f64> {
    let tr = best_rigid_transform(p.view(), g.view())?;
    let mut total = 0.0;
    for (a, b) in p.outer_iter().zip(g.outer_iter()) {
        let m = tr.apply_point([a[0] as f64, a[1] as f64, a[2] as f64]);
        let d = [m[0] - b[0] as f64, m[1] - b[1] as f64, m[2] - b[2] as f64];
        total += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    }
    Ok(total / p.shape()[0] as f64)
}

/// AME per frame: each predicted frame is rigidly aligned onto the ground-truth frame
/// ([`best_rigid_transform`]: rotation + translation, no scale, reflection excluded), then
/// MPJPE. `[T]`.
pub fn ame_per_frame(pred: ArrayView3<f32>, gt: ArrayView3<f32>) -> Result<Array1<f32>> {
    check_pair(pred, gt)?;
    pred.outer_iter()
        .zip(gt.outer_iter())
        .map(|(p, g)| frame_ame(&p, &g).map(|v| v as f32))
        .collect::<Result<Vec<f32>>>()
        .map(Array1::from)
}

// ---------------------------------------------------------------------------------------
// Horizons
// ---------------------------------------------------------------------------------------

/// Per-frame AME and JME of one predicted sequence (one person) at a frame rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceErrors {
    pub fps: f32,
    pub ame: Array1<f32>,
    pub jme: Array1<f32>,
}

impl SequenceErrors {
    /// Computes both per-frame errors of `pred` against `gt` (`[T, J, 3]`).
    pub fn new(pred: ArrayView3<f32>, gt: ArrayView3<f32>, fps: f32) -> Result<SequenceErrors> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(Error::InvalidInput(format!(
                "frame rate must be positive and finite, got {fps}"
            )));
        }
        Ok(SequenceErrors {
            fps,
            ame: ame_per_frame(pred, gt)?,
            jme: mpjpe_per_frame(pred, gt)?,
        })
    }

    pub fn frames(&self) -> usize {
        self.ame.len()
    }

    /// The mean AME over all frames: this sequence's whole-sequence AME (`None` for no
    /// frames).
    pub fn ame_mean(&self) -> Option<f32> {
        whole_mean(&self.ame)
    }

    /// The mean JME over all frames (`None` for no frames).
    pub fn jme_mean(&self) -> Option<f32> {
        whole_mean(&self.jme)
    }
}

fn whole_mean(v: &Array1<f32>) -> Option<f32> {
    (!v.is_empty()).then(|| mean_prefix(v, v.len()) as f32)
}

/// A horizon in seconds as the tables show it: one decimal, as the paper's horizons have
/// (`0.2`, `1.0`), more where one decimal would show another horizon (`0.25`).
pub fn horizon_label(horizon_s: f32) -> String {
    let short = format!("{horizon_s:.1}");
    if short.parse::<f32>() == Ok(horizon_s) {
        short
    } else {
        horizon_s.to_string()
    }
}

/// Refuses a list of horizons that is empty, holds a value that is not a positive, finite
/// number of seconds, or does not increase strictly (the tables' columns are read left to
/// right as ever longer predictions; a repeated column would be one figure shown twice).
/// Whether each horizon is at least one frame long depends on the frame rate:
/// [`horizon_frames`] checks that.
pub fn check_horizons(horizons_s: &[f32]) -> Result<()> {
    if horizons_s.is_empty() {
        return Err(Error::InvalidInput("no horizon given".into()));
    }
    if let Some(h) = horizons_s.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
        return Err(Error::InvalidInput(format!(
            "horizon {h} is not a positive, finite number of seconds"
        )));
    }
    if let Some(w) = horizons_s.windows(2).find(|w| w[1] <= w[0]) {
        return Err(Error::InvalidInput(format!(
            "horizons must increase, but {} s is followed by {} s",
            w[0], w[1]
        )));
    }
    Ok(())
}

/// Number of frames `n = round(h · fps)` that make up the first `horizon_s` seconds of a
/// sequence; the error "at" the horizon is that of frame `n − 1` (0-based), and a sequence
/// reaches the horizon when it has at least `n` frames. Errors when `n` would be 0.
pub fn horizon_frames(horizon_s: f32, fps: f32) -> Result<usize> {
    if !(horizon_s.is_finite() && horizon_s > 0.0 && fps.is_finite() && fps > 0.0) {
        return Err(Error::InvalidInput(format!(
            "horizon and frame rate must be positive, got {horizon_s} s at {fps} fps"
        )));
    }
    let n = (horizon_s as f64 * fps as f64).round();
    if n < 1.0 {
        return Err(Error::InvalidInput(format!(
            "horizon {horizon_s} s is shorter than one frame at {fps} fps"
        )));
    }
    Ok(n as usize)
}

/// One row of an [`ErrorReport`]: the errors at one horizon, averaged over the sequences
/// that reach it. `None` when no sequence does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonRow {
    pub horizon_s: f32,
    /// How many sequences reach this horizon (and are averaged).
    pub sequences: usize,
    /// Error of the frame at the horizon (frame `round(h·fps) − 1`): the ExPI convention.
    pub ame_at: Option<f32>,
    pub jme_at: Option<f32>,
    /// Error averaged over the first `round(h·fps)` frames ("prediction duration" h).
    pub ame_upto: Option<f32>,
    pub jme_upto: Option<f32>,
}

/// AME/JME of a set of sequences: whole-sequence means and per-horizon rows. Every
/// average gives each sequence equal weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorReport {
    pub sequences: usize,
    /// Total number of evaluated frames.
    pub frames: usize,
    /// Mean over sequences of each sequence's mean over all its frames.
    pub ame_mean: Option<f32>,
    pub jme_mean: Option<f32>,
    pub horizons: Vec<HorizonRow>,
}

fn mean_of(values: &[f64]) -> Option<f32> {
    if values.is_empty() {
        None
    } else {
        Some((values.iter().sum::<f64>() / values.len() as f64) as f32)
    }
}

fn mean_prefix(v: &Array1<f32>, n: usize) -> f64 {
    v.iter().take(n).map(|&x| x as f64).sum::<f64>() / n as f64
}

/// Builds the report for `sequences` at `horizons_s` (usually [`HORIZONS_S`]): each
/// horizon averages only the sequences long enough to reach it.
pub fn error_report(sequences: &[SequenceErrors], horizons_s: &[f32]) -> Result<ErrorReport> {
    for (k, s) in sequences.iter().enumerate() {
        if s.ame.len() != s.jme.len() || s.ame.is_empty() {
            return Err(Error::Shape(format!(
                "sequence {k}: {} AME and {} JME frames (need the same number, at least 1)",
                s.ame.len(),
                s.jme.len()
            )));
        }
        if s.ame.iter().chain(s.jme.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite(format!("errors of sequence {k}")));
        }
    }
    let mut rows = Vec::with_capacity(horizons_s.len());
    for &h in horizons_s {
        let (mut ame_at, mut jme_at, mut ame_upto, mut jme_upto) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for s in sequences {
            let n = horizon_frames(h, s.fps)?;
            if s.frames() >= n {
                ame_at.push(s.ame[n - 1] as f64);
                jme_at.push(s.jme[n - 1] as f64);
                ame_upto.push(mean_prefix(&s.ame, n));
                jme_upto.push(mean_prefix(&s.jme, n));
            }
        }
        rows.push(HorizonRow {
            horizon_s: h,
            sequences: ame_at.len(),
            ame_at: mean_of(&ame_at),
            jme_at: mean_of(&jme_at),
            ame_upto: mean_of(&ame_upto),
            jme_upto: mean_of(&jme_upto),
        });
    }
    let ame: Vec<f64> = sequences
        .iter()
        .map(|s| mean_prefix(&s.ame, s.frames()))
        .collect();
    let jme: Vec<f64> = sequences
        .iter()
        .map(|s| mean_prefix(&s.jme, s.frames()))
        .collect();
    Ok(ErrorReport {
        sequences: sequences.len(),
        frames: sequences.iter().map(SequenceErrors::frames).sum(),
        ame_mean: mean_of(&ame),
        jme_mean: mean_of(&jme),
        horizons: rows,
    })
}

/// How far the whole-sequence errors of single sequences are from their mean: the sample
/// standard deviation (divisor `n − 1`) across sequences of each sequence's mean AME and
/// JME, the spread behind [`ErrorReport::ame_mean`] and [`ErrorReport::jme_mean`]. `None`
/// for fewer than two sequences, where no spread can be estimated.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SequenceSpread {
    /// How many sequences (each counted once, whatever its length).
    pub sequences: usize,
    pub ame_std: Option<f32>,
    pub jme_std: Option<f32>,
}

/// The [`SequenceSpread`] of `sequences`.
pub fn sequence_spread(sequences: &[SequenceErrors]) -> SequenceSpread {
    let means = |pick: fn(&SequenceErrors) -> &Array1<f32>| -> Vec<f64> {
        sequences
            .iter()
            .filter(|s| !pick(s).is_empty())
            .map(|s| mean_prefix(pick(s), pick(s).len()))
            .collect()
    };
    SequenceSpread {
        sequences: sequences.len(),
        ame_std: sample_std(&means(|s| &s.ame)),
        jme_std: sample_std(&means(|s| &s.jme)),
    }
}

/// The sample standard deviation (divisor `n − 1`); `None` below two values.
fn sample_std(values: &[f64]) -> Option<f32> {
    if values.len() < 2 {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let squares: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    Some((squares / (n - 1.0)).sqrt() as f32)
}

/// One [`ErrorReport`] per class: `classes[k]` is the class of `sequences[k]`. The reports
/// are those [`error_report`] gives each class's sequences alone, keyed (and ordered) by
/// class.
pub fn error_reports_by_class(
    sequences: &[SequenceErrors],
    classes: &[&str],
    horizons_s: &[f32],
) -> Result<BTreeMap<String, ErrorReport>> {
    if sequences.len() != classes.len() {
        return Err(Error::Shape(format!(
            "{} sequences but {} classes",
            sequences.len(),
            classes.len()
        )));
    }
    let mut grouped: BTreeMap<&str, Vec<SequenceErrors>> = BTreeMap::new();
    for (s, class) in sequences.iter().zip(classes) {
        grouped.entry(class).or_default().push(s.clone());
    }
    grouped
        .into_iter()
        .map(|(class, seqs)| Ok((class.to_string(), error_report(&seqs, horizons_s)?)))
        .collect()
}

/// One row of a [`ClassMean`]: the errors at one horizon, averaged over the classes that
/// have a sequence reaching it (each class's own figure, [`HorizonRow`], counting once).
/// `None` when no class does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassMeanRow {
    pub horizon_s: f32,
    /// How many classes have a sequence reaching this horizon (and are averaged).
    pub classes: usize,
    pub ame_at: Option<f32>,
    pub jme_at: Option<f32>,
    pub ame_upto: Option<f32>,
    pub jme_upto: Option<f32>,
}

/// Errors averaged across classes, as the paper's tables ("AME (averaged across actions)"):
/// first each class's mean over its sequences ([`error_reports_by_class`]), then the plain
/// mean of those, so that every class weighs the same however many test sequences it has.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClassMean {
    /// How many classes the whole-sequence means average (those with a sequence).
    pub classes: usize,
    /// Mean over classes of each class's whole-sequence mean ([`ErrorReport::ame_mean`]).
    pub ame_mean: Option<f32>,
    pub jme_mean: Option<f32>,
    pub horizons: Vec<ClassMeanRow>,
}

/// The [`ClassMean`] of per-class reports (all at the same horizons, as
/// [`error_reports_by_class`] gives them). A class without sequences (possible only in
/// hand-built reports) counts nowhere; none at all gives `classes: 0`, no means and no
/// horizon rows.
pub fn class_mean(per_class: &BTreeMap<String, ErrorReport>) -> Result<ClassMean> {
    let Some(first) = per_class.values().next() else {
        return Ok(ClassMean::default());
    };
    let horizons: Vec<f32> = first.horizons.iter().map(|h| h.horizon_s).collect();
    for (class, report) in per_class {
        let own: Vec<f32> = report.horizons.iter().map(|h| h.horizon_s).collect();
        if own != horizons {
            return Err(Error::Shape(format!(
                "class {class:?} is reported at the horizons {own:?}, another class at \
                 {horizons:?}: class means need one set of horizons"
            )));
        }
    }
    let over_classes = |pick: &dyn Fn(&ErrorReport) -> Option<f32>| -> (usize, Option<f32>) {
        let values: Vec<f64> = per_class
            .values()
            .filter_map(|r| pick(r).map(f64::from))
            .collect();
        (values.len(), mean_of(&values))
    };
    let (classes, ame_mean) = over_classes(&|r| r.ame_mean);
    let (_, jme_mean) = over_classes(&|r| r.jme_mean);
    let rows = horizons
        .iter()
        .enumerate()
        .map(|(k, &horizon_s)| {
            // A class whose sequences all end before the horizon has `None` figures there.
            let at = |pick: fn(&HorizonRow) -> Option<f32>| {
                over_classes(&|r| {
                    let row = &r.horizons[k];
                    if row.sequences > 0 {
                        pick(row)
                    } else {
                        None
                    }
                })
            };
            let (classes, ame_at) = at(|h| h.ame_at);
            ClassMeanRow {
                horizon_s,
                classes,
                ame_at,
                jme_at: at(|h| h.jme_at).1,
                ame_upto: at(|h| h.ame_upto).1,
                jme_upto: at(|h| h.jme_upto).1,
            }
        })
        .collect();
    Ok(ClassMean {
        classes,
        ame_mean,
        jme_mean,
        horizons: rows,
    })
}

// ---------------------------------------------------------------------------------------
// AIF
// ---------------------------------------------------------------------------------------

/// Interpenetration flags of a two-person motion and their average per frame.
///
/// `flags[[t, i, j]]` refers to the transition from frame `t` to `t + 1` (so there are
/// `T − 1` rows) and to chain `i` of the first person against chain `j` of the second.
/// `counts[t]` is the number of flagged pairs of transition `t`, and
/// `mean = Σ counts / (T − 1)`: the average over the terms of the sum in section 4.3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Aif {
    pub threshold: f32,
    pub mean: f32,
    pub counts: Array1<u32>,
    pub flags: Array3<bool>,
}

impl Aif {
    /// Number of frame transitions (`T − 1`).
    pub fn transitions(&self) -> usize {
        self.counts.len()
    }

    /// Total number of flagged (transition, pair) events.
    pub fn total(&self) -> u64 {
        self.counts.iter().map(|&c| c as u64).sum()
    }
}

/// AIF over several sequences, pooled: all flagged events divided by all transitions (a
/// sequence counts in proportion to its length). `None` when there are no transitions.
pub fn pooled_aif(results: &[Aif]) -> Option<f32> {
    let transitions: usize = results.iter().map(Aif::transitions).sum();
    if transitions == 0 {
        return None;
    }
    let total: u64 = results.iter().map(Aif::total).sum();
    Some((total as f64 / transitions as f64) as f32)
}

fn check_threshold(threshold: f32) -> Result<()> {
    if threshold.is_finite() && threshold >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidInput(format!(
            "GLI jump threshold must be finite and non-negative, got {threshold}"
        )))
    }
}

fn check_gli<F: Float>(gli: &ArrayView3<F>, what: &str) -> Result<()> {
    let shape = gli.shape();
    if shape[0] < 2 || shape[1] != CHAINS || shape[2] != CHAINS {
        return Err(Error::Shape(format!(
            "{what} must be [T>=2, {CHAINS}, {CHAINS}] (AIF needs at least two frames), got {shape:?}"
        )));
    }
    if let Some(pos) = gli.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite(format!(
            "{what} at frame {}",
            pos / (CHAINS * CHAINS)
        )));
    }
    Ok(())
}

/// Builds the flags from a per-transition predicate on `(i, j, t)`.
fn build_aif(
    transitions: usize,
    threshold: f32,
    mut flagged: impl FnMut(usize, usize, usize) -> bool,
) -> Aif {
    let mut flags = Array3::from_elem((transitions, CHAINS, CHAINS), false);
    let mut counts = Array1::zeros(transitions);
    for t in 0..transitions {
        let mut c = 0u32;
        for i in 0..CHAINS {
            for j in 0..CHAINS {
                if flagged(t, i, j) {
                    flags[[t, i, j]] = true;
                    c += 1;
                }
            }
        }
        counts[t] = c;
    }
    let total: u64 = counts.iter().map(|&c: &u32| c as u64).sum();
    Aif {
        threshold,
        mean: (total as f64 / transitions as f64) as f32,
        counts,
        flags,
    }
}

fn jump<F: Float>(gli: &ArrayView3<F>, t: usize, i: usize, j: usize) -> f64 {
    (gli[[t + 1, i, j]] - gli[[t, i, j]])
        .abs()
        .to_f64()
        .unwrap_or(f64::INFINITY)
}

/// AIF from precomputed cross-person GLI matrices `[T, 6, 6]` of the prediction and the
/// ground truth: pair `(i, j)` is flagged at transition `t` when
/// `|G_pred(t+1) − G_pred(t)| > threshold` and `|G_gt(t+1) − G_gt(t)| <= threshold`.
pub fn aif_from_gli<F: Float>(
    pred_gli: ArrayView3<F>,
    gt_gli: ArrayView3<F>,
    threshold: f32,
) -> Result<Aif> {
    check_threshold(threshold)?;
    check_gli(&pred_gli, "predicted GLI")?;
    check_gli(&gt_gli, "ground-truth GLI")?;
    if pred_gli.shape() != gt_gli.shape() {
        return Err(Error::Shape(format!(
            "predicted GLI is {:?} but ground-truth GLI is {:?}",
            pred_gli.shape(),
            gt_gli.shape()
        )));
    }
    let th = threshold as f64;
    Ok(build_aif(pred_gli.shape()[0] - 1, threshold, |t, i, j| {
        jump(&pred_gli, t, i, j) > th && jump(&gt_gli, t, i, j) <= th
    }))
}

/// The cross GLI of two people checked first under the names `[a, b]` (so that an error
/// says which of a prediction's and a ground truth's people is wrong).
fn cross_gli_f64(
    layout: &Layout,
    a: ArrayView3<f32>,
    b: ArrayView3<f32>,
    names: [&str; 2],
) -> Result<Array3<f64>> {
    check_motion(a, layout.joint_count(), names[0])?;
    check_motion(b, layout.joint_count(), names[1])?;
    if a.shape()[0] != b.shape()[0] {
        return Err(Error::Shape(format!(
            "{} has {} frames, {} {}",
            names[0],
            a.shape()[0],
            names[1],
            b.shape()[0]
        )));
    }
    let a64 = a.mapv(|v| v as f64);
    let b64 = b.mapv(|v| v as f64);
    cross_gli(layout, a64.view(), b64.view())
}

/// AIF of a predicted two-person motion against the ground truth (section 4.3). For
/// reactive prediction pass the same leader twice: `aif(layout, leader, pred, leader, gt, t)`.
/// GLIs are computed in f64. All four motions are `[T >= 2, J, 3]`.
pub fn aif(
    layout: &Layout,
    pred_a: ArrayView3<f32>,
    pred_b: ArrayView3<f32>,
    gt_a: ArrayView3<f32>,
    gt_b: ArrayView3<f32>,
    threshold: f32,
) -> Result<Aif> {
    check_threshold(threshold)?;
    let p = cross_gli_f64(
        layout,
        pred_a,
        pred_b,
        ["predicted leader", "predicted follower"],
    )?;
    let g = cross_gli_f64(
        layout,
        gt_a,
        gt_b,
        ["ground-truth leader", "ground-truth follower"],
    )?;
    if pred_a.shape()[0] != gt_a.shape()[0] {
        return Err(Error::Shape(format!(
            "the prediction has {} frames, the ground truth {}",
            pred_a.shape()[0],
            gt_a.shape()[0]
        )));
    }
    aif_from_gli(p.view(), g.view(), threshold)
}

/// Ground-truth-free variant from a GLI matrix sequence `[T, 6, 6]`: pair `(i, j)` is
/// flagged at transition `t` when `|G(t+1) − G(t)| > threshold`.
pub fn interpenetration_flags_from_gli<F: Float>(
    gli: ArrayView3<F>,
    threshold: f32,
) -> Result<Aif> {
    check_threshold(threshold)?;
    check_gli(&gli, "GLI")?;
    let th = threshold as f64;
    Ok(build_aif(gli.shape()[0] - 1, threshold, |t, i, j| {
        jump(&gli, t, i, j) > th
    }))
}

/// Ground-truth-free interpenetration flags of one two-person motion (used by the Blender
/// add-on, which has no ground truth). `a`, `b` are `[T >= 2, J, 3]`.
pub fn interpenetration_flags(
    layout: &Layout,
    a: ArrayView3<f32>,
    b: ArrayView3<f32>,
    threshold: f32,
) -> Result<Aif> {
    check_threshold(threshold)?;
    let g = cross_gli_f64(layout, a, b, ["first person", "second person"])?;
    interpenetration_flags_from_gli(g.view(), threshold)
}
