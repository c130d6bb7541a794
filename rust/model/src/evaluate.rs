//! Evaluation (paper section 4.3): AME at the horizons, whole-sequence AME, JME and AIF of a
//! model or a baseline on a protocol's test sequences, using the core's metrics.

use std::collections::BTreeMap;

use ndarray::{s, Array2, Array3, ArrayView2, ArrayView3};
use serde::{Deserialize, Serialize};
use topoformer_core::datasets::Sequence;
use topoformer_core::features::{fit_normalisation, Normalisation};
use topoformer_core::metrics::{
    aif, class_mean, error_report, error_reports_by_class, horizon_label, pooled_aif,
    procrustes_mean, procrustes_median, sequence_spread, Aif, ClassMean, ErrorReport,
    SequenceErrors, SequenceSpread, DEFAULT_AIF_THRESHOLD,
};
use topoformer_core::skeleton::Layout;

use crate::error::{ModelError, Result};

/// The figures of one method on one test set.
///
/// The fields after `predict_s` came later than the others: they read as empty from a
/// report that lacks them (`serde(default)`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MethodResult {
    /// Method name (checkpoint + decoding, or baseline).
    pub name: String,
    /// AME / JME report (metres) with per-horizon sequence counts: every sequence weighs
    /// the same.
    pub report: ErrorReport,
    /// Pooled AIF (flagged cross-pair GLI jumps per frame transition): `aif_flagged /
    /// aif_transitions`.
    pub aif: Option<f32>,
    /// Flagged (transition, chain pair) events over all test sequences.
    #[serde(default)]
    pub aif_flagged: u64,
    /// Frame transitions the AIF pools over (`T − 1` per sequence).
    #[serde(default)]
    pub aif_transitions: usize,
    /// Seconds spent predicting the whole test set.
    pub predict_s: f64,
    /// Standard deviation across sequences of their whole-sequence AME and JME.
    #[serde(default)]
    pub spread: SequenceSpread,
    /// The paper's average "across actions": the mean over classes of `per_class`.
    #[serde(default)]
    pub class_mean: ClassMean,
    /// The report of each class's sequences alone, by class label.
    #[serde(default)]
    pub per_class: BTreeMap<String, ErrorReport>,
    /// Every scored sequence's own whole-sequence figures, in test order.
    #[serde(default)]
    pub per_sequence: Vec<SequenceResult>,
}

/// The whole-sequence figures of one test sequence under one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceResult {
    /// The sequence's id in its dataset (`s02s06/01/001`).
    pub id: String,
    /// Its class label.
    pub class: String,
    pub frames: usize,
    /// Mean AME over its frames (metres).
    pub ame_mean: Option<f32>,
    /// Mean JME over its frames (metres).
    pub jme_mean: Option<f32>,
}

/// Scores predictions `preds[k]` (world frame) against `test[k]`'s follower, at the
/// horizons `horizons_s` (usually `metrics::HORIZONS_S`).
pub fn score(
    name: &str,
    layout: &Layout,
    test: &[Sequence],
    preds: &[Array3<f32>],
    predict_s: f64,
    horizons_s: &[f32],
) -> Result<MethodResult> {
    if test.len() != preds.len() {
        return Err(ModelError::Input(format!(
            "{} test sequences but {} predictions",
            test.len(),
            preds.len()
        )));
    }
    let mut errors = Vec::with_capacity(test.len());
    let mut aifs: Vec<Aif> = Vec::with_capacity(test.len());
    for (seq, pred) in test.iter().zip(preds) {
        let it = &seq.interaction;
        errors.push(
            SequenceErrors::new(pred.view(), it.follower.view(), it.fps)
                .map_err(|e| ModelError::Input(format!("{}: {e}", seq.id)))?,
        );
        if it.frames() >= 2 {
            aifs.push(
                aif(
                    layout,
                    it.leader.view(),
                    pred.view(),
                    it.leader.view(),
                    it.follower.view(),
                    DEFAULT_AIF_THRESHOLD,
                )
                .map_err(|e| ModelError::Input(format!("{}: {e}", seq.id)))?,
            );
        }
    }
    let classes: Vec<&str> = test.iter().map(|s| s.interaction.action.as_str()).collect();
    let per_class = error_reports_by_class(&errors, &classes, horizons_s)?;
    let per_sequence = test
        .iter()
        .zip(&errors)
        .map(|(seq, e)| SequenceResult {
            id: seq.id.clone(),
            class: seq.interaction.action.clone(),
            frames: e.frames(),
            ame_mean: e.ame_mean(),
            jme_mean: e.jme_mean(),
        })
        .collect();
    Ok(MethodResult {
        name: name.to_string(),
        report: error_report(&errors, horizons_s)?,
        aif: pooled_aif(&aifs),
        aif_flagged: aifs.iter().map(Aif::total).sum(),
        aif_transitions: aifs.iter().map(Aif::transitions).sum(),
        predict_s,
        spread: sequence_spread(&errors),
        class_mean: class_mean(&per_class)?,
        per_class,
        per_sequence,
    })
}

/// Transform of the leader's frame `t` alone (root to the origin, facing +Y).
fn frame_transform(
    layout: &Layout,
    leader: ArrayView3<f32>,
    t: usize,
) -> Result<topoformer_core::features::WindowTransform> {
    Ok(fit_normalisation(
        layout,
        leader.slice(s![t..t + 1, .., ..]),
        Normalisation::FirstPersonFacing,
    )?)
}

/// Baseline: the mean training follower pose, expressed in the leader's body frame of each
/// frame, placed relative to the leader frame by frame.
#[derive(Debug, Clone)]
pub struct MeanPoseBaseline {
    /// Mean follower `[J, 3]` in the leader's per-frame body frame.
    pub pose: Array2<f32>,
}

impl MeanPoseBaseline {
    /// Averages every training frame.
    pub fn fit(layout: &Layout, train: &[Sequence]) -> Result<Self> {
        let j = layout.joint_count();
        let mut sum = Array2::<f64>::zeros((j, 3));
        let mut n = 0f64;
        for seq in train {
            let it = &seq.interaction;
            for t in 0..it.frames() {
                let tr = frame_transform(layout, it.leader.view(), t)?;
                let f = tr.to_normalised(it.follower.slice(s![t..t + 1, .., ..]))?;
                sum += &f.index_axis(ndarray::Axis(0), 0).mapv(|v| v as f64);
                n += 1.0;
            }
        }
        if n == 0.0 {
            return Err(ModelError::Input(
                "no training frames for the mean pose".into(),
            ));
        }
        Ok(Self {
            pose: (sum / n).mapv(|v| v as f32),
        })
    }

    /// Places the mean pose relative to every leader frame.
    pub fn predict(&self, layout: &Layout, leader: ArrayView3<f32>) -> Result<Array3<f32>> {
        let t = leader.shape()[0];
        let j = layout.joint_count();
        let mut out = Array3::zeros((t, j, 3));
        let pose = self
            .pose
            .clone()
            .into_shape_with_order((1, j, 3))
            .map_err(|e| ModelError::Input(e.to_string()))?;
        for f in 0..t {
            let tr = frame_transform(layout, leader, f)?;
            out.slice_mut(s![f..f + 1, .., ..])
                .assign(&tr.to_world(pose.view())?);
        }
        Ok(out)
    }
}

/// Which single pose per class a [`ClassPoseBaseline`] holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClassPose {
    /// The Procrustes mean of the class's training frames (core `metrics::procrustes_mean`).
    #[default]
    Mean,
    /// Their Procrustes median (core `metrics::procrustes_median`): the pose of least mean
    /// joint distance, what AME measures, so the best a single pose per class does on AME.
    Median,
}

impl ClassPose {
    /// This pose of `frames` (all `[J, 3]`).
    pub fn of(self, frames: &[ArrayView2<f32>]) -> topoformer_core::Result<Array2<f32>> {
        match self {
            ClassPose::Mean => procrustes_mean(frames, PROCRUSTES_ITERATIONS),
            ClassPose::Median => procrustes_median(frames, MEDIAN_ITERATIONS),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ClassPose::Mean => "class mean pose",
            ClassPose::Median => "class median pose",
        }
    }
}

/// Baseline: one follower pose per class, placed in the leader's body frame frame by frame.
///
/// Unlike [`MeanPoseBaseline`], whose plain average blurs poses seen from different angles,
/// the pose is a Procrustes mean or median of the class's training frames ([`ClassPose`]),
/// placed where the class's plain mean stands. It measures what the class label alone
/// predicts: a model has learnt from the leader's motion only what it gains over it.
#[derive(Debug, Clone)]
pub struct ClassPoseBaseline {
    /// Per class label, the follower `[J, 3]` in the leader's per-frame body frame.
    pub poses: BTreeMap<String, Array2<f32>>,
    /// Which pose it is.
    pub kind: ClassPose,
}

impl ClassPoseBaseline {
    /// The Procrustes mean of the training frames of every class.
    pub fn fit(layout: &Layout, train: &[Sequence]) -> Result<Self> {
        Self::fit_kind(layout, train, ClassPose::Mean)
    }

    /// The pose `kind` of the training frames of every class.
    pub fn fit_kind(layout: &Layout, train: &[Sequence], kind: ClassPose) -> Result<Self> {
        let mut frames: BTreeMap<String, Vec<Array2<f32>>> = BTreeMap::new();
        for seq in train {
            let it = &seq.interaction;
            let class = frames.entry(it.action.clone()).or_default();
            for t in 0..it.frames() {
                let tr = frame_transform(layout, it.leader.view(), t)?;
                let f = tr.to_normalised(it.follower.slice(s![t..t + 1, .., ..]))?;
                class.push(f.index_axis(ndarray::Axis(0), 0).to_owned());
            }
        }
        if frames.is_empty() {
            return Err(ModelError::Input(format!(
                "no training frames for the {}",
                kind.name()
            )));
        }
        let poses = frames
            .into_iter()
            .map(|(action, frames)| {
                let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
                let pose = kind.of(&views).map_err(|e| {
                    ModelError::Input(format!("{} of {action:?}: {e}", kind.name()))
                })?;
                Ok((action, pose))
            })
            .collect::<Result<_>>()?;
        Ok(Self { poses, kind })
    }

    /// Whether the training data had a sequence of `action` (a class seen only in testing
    /// has no pose: [`ClassPoseBaseline::predict`] refuses it).
    pub fn knows(&self, action: &str) -> bool {
        self.poses.contains_key(action)
    }

    /// Places the pose of `action` relative to every leader frame.
    pub fn predict(
        &self,
        layout: &Layout,
        leader: ArrayView3<f32>,
        action: &str,
    ) -> Result<Array3<f32>> {
        let pose = self.poses.get(action).ok_or_else(|| {
            ModelError::Input(format!(
                "{}: no training sequence of class {action:?}",
                self.kind.name()
            ))
        })?;
        let t = leader.shape()[0];
        let j = layout.joint_count();
        let pose = pose
            .view()
            .into_shape_with_order((1, j, 3))
            .map_err(|e| ModelError::Input(e.to_string()))?;
        let mut out = Array3::zeros((t, j, 3));
        for f in 0..t {
            let tr = frame_transform(layout, leader, f)?;
            out.slice_mut(s![f..f + 1, .., ..])
                .assign(&tr.to_world(pose)?);
        }
        Ok(out)
    }
}

/// Rounds of the Procrustes median: each moves the joints by a few Weiszfeld steps, which
/// converge more slowly than an average (on the follower frames of SBU's InterFormer
/// training split, rounds 6 → 8 move a class's median by at most 0.09 mm, 8 → 10 by at most
/// 0.005 mm, 10 → 40 by less than 0.001 mm).
pub const MEDIAN_ITERATIONS: usize = 10;

/// Align-then-average rounds of the Procrustes means (the mean moves by well under a
/// millimetre after the third on SBU).
pub const PROCRUSTES_ITERATIONS: usize = 4;

/// Baseline: the leader reflected in a mirror plane in front of it (facing it), with left
/// and right joints swapped so the labels stay anatomical. The plane sits at half the mean
/// training leader–follower distance along the leader's facing direction.
#[derive(Debug, Clone)]
pub struct MirrorBaseline {
    /// Distance from the leader's root to the mirror plane (metres).
    pub plane: f32,
}

impl MirrorBaseline {
    /// Fits the plane distance on the training data.
    pub fn fit(layout: &Layout, train: &[Sequence]) -> Result<Self> {
        let (mut sum, mut n) = (0f64, 0f64);
        for seq in train {
            let it = &seq.interaction;
            for t in 0..it.frames() {
                let tr = frame_transform(layout, it.leader.view(), t)?;
                let f = tr.to_normalised(it.follower.slice(s![t..t + 1, .., ..]))?;
                sum += f[[0, layout.root, 1]] as f64;
                n += 1.0;
            }
        }
        if n == 0.0 {
            return Err(ModelError::Input(
                "no training frames for the mirror baseline".into(),
            ));
        }
        Ok(Self {
            plane: (sum / n / 2.0) as f32,
        })
    }

    /// Mirrors every leader frame.
    pub fn predict(&self, layout: &Layout, leader: ArrayView3<f32>) -> Result<Array3<f32>> {
        let t = leader.shape()[0];
        let j = layout.joint_count();
        let mut out = Array3::zeros((t, j, 3));
        for f in 0..t {
            let tr = frame_transform(layout, leader, f)?;
            let l = tr.to_normalised(leader.slice(s![f..f + 1, .., ..]))?;
            let mut m = Array3::zeros((1, j, 3));
            for k in 0..j {
                let src = layout.mirror[k];
                m[[0, k, 0]] = l[[0, src, 0]];
                m[[0, k, 1]] = 2.0 * self.plane - l[[0, src, 1]];
                m[[0, k, 2]] = l[[0, src, 2]];
            }
            out.slice_mut(s![f..f + 1, .., ..])
                .assign(&tr.to_world(m.view())?);
        }
        Ok(out)
    }
}

fn mm(v: Option<f32>) -> String {
    v.map_or("–".to_string(), |v| format!("{:.1}", v * 1000.0))
}

/// The heading and alignment rows of a table with a column per horizon of `first`, then
/// the columns `tail` (`" whole seq. AME |"`, with `tail_columns` of them).
fn table_head(first: &MethodResult, tail: &str, tail_columns: usize) -> String {
    let mut s = String::from("| method |");
    for h in &first.report.horizons {
        s.push_str(&format!(" {} s |", horizon_label(h.horizon_s)));
    }
    s.push_str(tail);
    s.push_str("\n|---|");
    for _ in 0..first.report.horizons.len() + tail_columns {
        s.push_str("---:|");
    }
    s.push('\n');
    s
}

/// The paper's tables as markdown: AME at each horizon (with the number of sequences that
/// reach it), whole-sequence AME and JME, AIF; AME over the first h seconds; JME at each
/// horizon; and AME averaged across classes (with the number of classes averaged), the
/// paper's own average.
pub fn markdown(title: &str, results: &[MethodResult]) -> String {
    let mut s = format!("### {title}\n\n");
    let Some(first) = results.first() else {
        return s + "(no results)\n";
    };
    s.push_str("AME (mm) at the prediction horizon (error of the frame at h, Kabsch-aligned):\n\n");
    s.push_str(&table_head(first, " whole seq. AME | JME | AIF |", 3));
    s.push_str(&count_row("*sequences*", first, " *{}* | | |"));
    for r in results {
        s.push_str(&format!("| {} |", r.name));
        for h in &r.report.horizons {
            s.push_str(&format!(" {} |", mm(h.ame_at)));
        }
        s.push_str(&format!(
            " {} | {} | {} |\n",
            mm(r.report.ame_mean),
            mm(r.report.jme_mean),
            r.aif.map_or("–".into(), |a| format!("{a:.5}"))
        ));
        s.push_str(&own_count_row(r, first, " *{}* | | |"));
    }
    // The same sequences reach each horizon here (a sequence's first h seconds are there
    // when its frame at h is): the same count rows, so that this table, read alone, says
    // that a later horizon may average fewer, other sequences than an earlier one.
    s.push_str("\nAME (mm) averaged over the first h seconds:\n\n");
    s.push_str(&table_head(first, "", 0));
    s.push_str(&count_row("*sequences*", first, ""));
    for r in results {
        s.push_str(&format!("| {} |", r.name));
        for h in &r.report.horizons {
            s.push_str(&format!(" {} |", mm(h.ame_upto)));
        }
        s.push('\n');
        s.push_str(&own_count_row(r, first, ""));
    }
    s.push_str("\nJME (mm) at the prediction horizon (error of the frame at h, not aligned):\n\n");
    s.push_str(&table_head(first, " whole seq. JME |", 1));
    s.push_str(&count_row("*sequences*", first, " *{}* |"));
    for r in results {
        s.push_str(&format!("| {} |", r.name));
        for h in &r.report.horizons {
            s.push_str(&format!(" {} |", mm(h.jme_at)));
        }
        s.push_str(&format!(" {} |\n", mm(r.report.jme_mean)));
        s.push_str(&own_count_row(r, first, " *{}* |"));
    }
    // The tables above give every sequence one weight, this one every class: they differ
    // where the classes have unequal numbers of test sequences (SBU, CHI3D).
    s.push_str(
        "\nAME (mm) averaged across actions (the paper's tables): each class's mean over its \
         sequences, then the mean over the classes:\n\n",
    );
    s.push_str(&table_head(first, " whole seq. AME |", 1));
    s.push_str(&class_count_row("*classes*", first));
    for r in results {
        s.push_str(&format!("| {} |", r.name));
        for h in &r.class_mean.horizons {
            s.push_str(&format!(" {} |", mm(h.ame_at)));
        }
        s.push_str(&format!(" {} |\n", mm(r.class_mean.ame_mean)));
        if class_counts(r) != class_counts(first) {
            s.push_str(&class_count_row("*classes of the row above*", r));
        }
    }
    s
}

/// A row of the number of sequences each horizon averages over, labelled `label`, then
/// `tail` (with `{}` the whole-sequence count) for the table's other columns.
fn count_row(label: &str, r: &MethodResult, tail: &str) -> String {
    let mut s = format!("| {label} |");
    for h in &r.report.horizons {
        s.push_str(&format!(" *{}* |", h.sequences));
    }
    s.push_str(&tail.replace("{}", &r.report.sequences.to_string()));
    s.push('\n');
    s
}

/// The counts of a row scored on other sequences than the first row (a class-pose
/// baseline without the test takes of a class it has no pose for), under it: the header's
/// are not its. Empty when they are the same.
fn own_count_row(r: &MethodResult, first: &MethodResult, tail: &str) -> String {
    let counts = |r: &MethodResult| -> Vec<usize> {
        let mut c: Vec<usize> = r.report.horizons.iter().map(|h| h.sequences).collect();
        c.push(r.report.sequences);
        c
    };
    if counts(r) == counts(first) {
        return String::new();
    }
    count_row("*sequences of the row above*", r, tail)
}

/// How many classes each horizon of `r`'s class mean averages, then its whole-sequence
/// count.
fn class_counts(r: &MethodResult) -> Vec<usize> {
    let mut c: Vec<usize> = r.class_mean.horizons.iter().map(|h| h.classes).collect();
    c.push(r.class_mean.classes);
    c
}

/// A row of [`class_counts`], labelled `label`.
fn class_count_row(label: &str, r: &MethodResult) -> String {
    let mut s = format!("| {label} |");
    for n in class_counts(r) {
        s.push_str(&format!(" *{n}* |"));
    }
    s.push('\n');
    s
}
