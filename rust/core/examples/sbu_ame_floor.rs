//! What a static follower pose can reach under AME on an SBU protocol, and how much of it
//! the leader reveals (docs/results.md, "What limits AME on SBU").
//!
//! `cargo run --release -p topoformer-core --example sbu_ame_floor -- ../shared/data/sbu-kinect sbu-interformer`
//!
//! Whole-sequence AME (mm, mean over test sequences) of one pose per sequence:
//! - the class's Procrustes mean follower pose (the eval table's `baseline: class mean pose`);
//! - the same pose rebuilt with the test follower's own bone lengths (an oracle for body
//!   size: what knowing the follower's body would add);
//! - the test follower's own Procrustes mean pose (an oracle: the best single pose for the
//!   take, so the rest of the error is motion within the take), also per class;
//! - the class's Procrustes median follower pose (the eval's `baseline: class median pose`),
//!   the single pose of least mean joint distance — what AME measures; also with every
//!   training take weighted equally (each resampled to 46 frames), as the test mean weighs
//!   them, and one median per slice of the take's normalised time (not one pose: whether
//!   the timing within the take adds anything);
//! - retrieval: the Procrustes median of the followers of the k training takes of the class
//!   whose leaders are nearest — by the leader's mean pose in its own body frame (what the
//!   network sees), or by the way it faces in the sensor's frame (what it does not) — for
//!   several k, reading off the best of which again chooses on the test set;
//! - the class's median pose rebuilt with a guessed body: the median bone lengths of the
//!   followers of the k training takes (any class) whose leader's body — its median bone
//!   lengths — is nearest, for several k (whether the leader's body tells the follower's:
//!   SBU's subjects recur between takes), and with the follower's own bone lengths (oracle);
//! - the class pose plus a ridge regression of the take's pose offset on the leader's
//!   per-sequence features — its bone lengths and mean pose, or where it stands and faces in
//!   the sensor's frame — for a sweep of the ridge weight: reading off the best of the
//!   sweep chooses it on the test set, an optimistic bound for a linear map.
//!
//! Then placement: the whole-sequence JME of the class's mean follower placed relative to the
//! leader's first frame, its mean over the window, or its current frame (docs/model.md,
//! "Normalisation").

use std::path::PathBuf;

use ndarray::{s, Array2, Array3, ArrayView2, Axis};
use topoformer_core::body;
use topoformer_core::datasets::protocol::{load_split, Protocol, Sequence};
use topoformer_core::features::{fit_normalisation, Normalisation, WindowTransform};
use topoformer_core::metrics::{procrustes_mean, procrustes_median, rigidly_aligned};
use topoformer_core::skeleton::Layout;

fn poses(motion: &Array3<f32>) -> Vec<Array2<f32>> {
    (0..motion.shape()[0])
        .map(|f| motion.slice(s![f, .., ..]).to_owned())
        .collect()
}

fn mean_pose(frames: &[Array2<f32>]) -> Array2<f32> {
    let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
    procrustes_mean(&views, 4).expect("poses of one shape")
}

fn median_pose(frames: &[Array2<f32>]) -> Array2<f32> {
    let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
    procrustes_median(&views, 10).expect("poses of one shape")
}

/// Whole-sequence AME (m) of holding `pose` against the frames `truth`.
fn ame(pose: ArrayView2<f32>, truth: &[Array2<f32>]) -> f64 {
    let per_frame = |g: &Array2<f32>| {
        let a = rigidly_aligned(pose, g.view()).expect("same shape");
        let sum: f32 = (&a - g)
            .outer_iter()
            .map(|d| d.iter().map(|v| v * v).sum::<f32>().sqrt())
            .sum();
        (sum / g.nrows() as f32) as f64
    };
    truth.iter().map(per_frame).sum::<f64>() / truth.len() as f64
}

/// The take's body: each bone's median length over the frames of `motion`.
fn body(layout: &Layout, motion: &Array3<f32>) -> Vec<f32> {
    body::bone_lengths(layout, motion.view()).expect("a motion of the layout")
}

/// The bone lengths of one pose.
fn pose_body(layout: &Layout, pose: &Array2<f32>) -> Vec<f32> {
    body::bone_lengths(layout, pose.view().insert_axis(Axis(0))).expect("a pose of the layout")
}

/// `pose` with each bone's direction kept and its length set to `lengths[b]`.
fn with_bone_lengths(layout: &Layout, pose: &Array2<f32>, lengths: &[f32]) -> Array2<f32> {
    body::with_bone_lengths(layout, pose.view().insert_axis(Axis(0)), lengths)
        .expect("a pose of the layout and positive lengths")
        .index_axis_move(Axis(0), 0)
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// A training sample: features, targets.
type Sample = (Vec<f64>, Vec<f64>);

/// Per-sequence features.
type Features<'a> = &'a dyn Fn(&Sequence) -> Vec<f64>;

/// Ridge regressions of targets on standardised features, one per ridge weight λ.
struct Ridge {
    samples: usize,
    mean_x: Vec<f64>,
    std_x: Vec<f64>,
    mean_y: Vec<f64>,
    weights: Vec<Vec<Vec<f64>>>,
}

impl Ridge {
    fn fit(train: &[Sample], lambdas: &[f64]) -> Ridge {
        let n = train.len() as f64;
        let (dims, values) = (train[0].0.len(), train[0].1.len());
        let mean = |pick: &dyn Fn(&Sample) -> f64| train.iter().map(pick).sum::<f64>() / n;
        let mean_x: Vec<f64> = (0..dims).map(|k| mean(&|t| t.0[k])).collect();
        let std_x: Vec<f64> = (0..dims)
            .map(|k| mean(&|t| (t.0[k] - mean_x[k]).powi(2)).sqrt().max(1e-9))
            .collect();
        let mean_y: Vec<f64> = (0..values).map(|k| mean(&|t| t.1[k])).collect();
        let xs: Vec<Vec<f64>> = train
            .iter()
            .map(|t| (0..dims).map(|k| (t.0[k] - mean_x[k]) / std_x[k]).collect())
            .collect();
        let ys: Vec<Vec<f64>> = train
            .iter()
            .map(|t| t.1.iter().zip(&mean_y).map(|(v, m)| v - m).collect())
            .collect();
        let weights = lambdas.iter().map(|&l| solve_ridge(&xs, &ys, l)).collect();
        Ridge {
            samples: train.len(),
            mean_x,
            std_x,
            mean_y,
            weights,
        }
    }

    /// The prediction of every λ's regression for features `x`.
    fn predict(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let xs: Vec<f64> = x
            .iter()
            .zip(self.mean_x.iter().zip(&self.std_x))
            .map(|(v, (m, s))| (v - m) / s)
            .collect();
        self.weights
            .iter()
            .map(|w| {
                (0..self.mean_y.len())
                    .map(|k| {
                        self.mean_y[k] + xs.iter().zip(w).map(|(x, row)| x * row[k]).sum::<f64>()
                    })
                    .collect()
            })
            .collect()
    }
}

/// Solves `(XᵀX + λI) W = XᵀY` by Gauss–Jordan elimination (small systems).
fn solve_ridge(x: &[Vec<f64>], y: &[Vec<f64>], lambda: f64) -> Vec<Vec<f64>> {
    let (d, o) = (x[0].len(), y[0].len());
    let mut a = vec![vec![0.0; d + o]; d];
    for (xi, yi) in x.iter().zip(y) {
        for p in 0..d {
            for q in 0..d {
                a[p][q] += xi[p] * xi[q];
            }
            for q in 0..o {
                a[p][d + q] += xi[p] * yi[q];
            }
        }
    }
    for (p, row) in a.iter_mut().enumerate() {
        row[p] += lambda;
    }
    for i in 0..d {
        let pivot = a[i][i];
        a[i].iter_mut().for_each(|v| *v /= pivot);
        let row_i = a[i].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != i && row[i] != 0.0 {
                let f = row[i];
                row.iter_mut().zip(&row_i).for_each(|(v, w)| *v -= f * w);
            }
        }
    }
    a.into_iter().map(|row| row[d..].to_vec()).collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let root = PathBuf::from(args.next().unwrap_or("../shared/data/sbu-kinect".into()));
    let protocol = Protocol::parse(&args.next().unwrap_or("sbu-interformer".into()))
        .unwrap_or_else(|e| panic!("{e}"));
    let split = load_split(&root, protocol).unwrap_or_else(|e| panic!("{e}"));
    let layout = split.train[0].interaction.layout.layout();
    let class_of = |q: &Sequence| q.interaction.action.clone();
    let mut classes: Vec<String> = split.train.iter().map(class_of).collect();
    classes.sort();
    classes.dedup();
    // The class's training follower frames, each take's frames chosen by `pick` (given the
    // take's frames, it returns the ones to use).
    let picked_class_frames = |class: &str, pick: &dyn Fn(Vec<Array2<f32>>) -> Vec<Array2<f32>>| {
        split
            .train
            .iter()
            .filter(|q| q.interaction.action == class)
            .flat_map(|q| pick(poses(&q.interaction.follower)))
            .collect::<Vec<_>>()
    };
    let class_frames = |class: &str| picked_class_frames(class, &|all| all);
    let class_poses: Vec<_> = classes
        .iter()
        .map(|c| mean_pose(&class_frames(c)))
        .collect();
    let class_medians: Vec<_> = classes
        .iter()
        .map(|c| median_pose(&class_frames(c)))
        .collect();
    // Every take resampled to 46 frames (SBU's longest), so that each weighs the same, as
    // in the test mean.
    let resampled = |all: Vec<Array2<f32>>| -> Vec<Array2<f32>> {
        (0..46).map(|i| all[i * all.len() / 46].clone()).collect()
    };
    let take_medians: Vec<_> = classes
        .iter()
        .map(|c| median_pose(&picked_class_frames(c, &resampled)))
        .collect();
    let index = |q: &Sequence| classes.iter().position(|c| *c == q.interaction.action);
    // A time-varying class pose: the class's median follower pose in each of `bins` equal
    // slices of the take's normalised time, held over the test frames of that slice.
    let bin_of = |t: usize, frames: usize, bins: usize| (t * bins / frames).min(bins - 1);
    let bin_counts = [2, 3, 5];
    let time_medians: Vec<Vec<Vec<Array2<f32>>>> = bin_counts
        .iter()
        .map(|&bins| {
            classes
                .iter()
                .map(|c| {
                    (0..bins)
                        .map(|b| {
                            let slice = |all: Vec<Array2<f32>>| {
                                let n = all.len();
                                (0..n)
                                    .filter(|&t| bin_of(t, n, bins) == b)
                                    .map(|t| all[t].clone())
                                    .collect()
                            };
                            median_pose(&picked_class_frames(c, &slice))
                        })
                        .collect()
                })
                .collect()
        })
        .collect();

    // Leader features per sequence: bone lengths, then the mean pose aligned onto a template.
    let template = mean_pose(
        &split
            .train
            .iter()
            .flat_map(|q| poses(&q.interaction.leader))
            .step_by(5)
            .collect::<Vec<_>>(),
    );
    let static_features = |q: &Sequence| -> Vec<f64> {
        let lead = mean_pose(&poses(&q.interaction.leader));
        let aligned = rigidly_aligned(lead.view(), template.view()).expect("same shape");
        pose_body(layout, &lead)
            .into_iter()
            .chain(aligned.iter().copied())
            .map(f64::from)
            .collect()
    };
    // Where the leader stands and faces in the sensor's frame: mean torso position and
    // mean shoulder-to-shoulder vector (Kinect-15 joints 2, 3 and 6).
    let placement_features = |q: &Sequence| -> Vec<f64> {
        let lead = &q.interaction.leader;
        let frames = lead.shape()[0] as f64;
        let mean = |f: &dyn Fn(usize, usize) -> f32| -> Vec<f64> {
            (0..3)
                .map(|k| (0..lead.shape()[0]).map(|t| f(t, k) as f64).sum::<f64>() / frames)
                .collect()
        };
        let mut v = mean(&|t, k| lead[[t, 2, k]]);
        v.extend(mean(&|t, k| lead[[t, 3, k]] - lead[[t, 6, k]]));
        v
    };
    // Retrieval keys: the leader's mean pose in its own body frame (aligned onto the
    // template), and the direction of its shoulder axis in the sensor's frame.
    let body_frame_pose = |q: &Sequence| -> Vec<f64> {
        let lead = mean_pose(&poses(&q.interaction.leader));
        let aligned = rigidly_aligned(lead.view(), template.view()).expect("same shape");
        aligned.iter().map(|&v| v as f64).collect()
    };
    let facing = |q: &Sequence| -> Vec<f64> {
        let shoulders = placement_features(q)[3..6].to_vec();
        let norm = shoulders
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt()
            .max(1e-9);
        shoulders.iter().map(|v| v / norm).collect()
    };
    let retrieval_keys: [(&str, Features); 2] = [
        ("the leader's mean pose in its body frame", &body_frame_pose),
        ("the leader's facing in the sensor frame", &facing),
    ];
    let neighbour_counts = [10, 15, 20];
    // The training takes of class `c`, nearest to `key` first.
    let nearest = |key_of: Features, key: &[f64], c: usize| -> Vec<&Sequence> {
        let mut candidates: Vec<(f64, &Sequence)> = split
            .train
            .iter()
            .filter(|t| t.interaction.action == classes[c])
            .map(|t| {
                let d = key_of(t)
                    .iter()
                    .zip(key)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>();
                (d, t)
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        candidates.into_iter().map(|(_, t)| t).collect()
    };
    // The take's pose offset from its class pose, both rigidly aligned.
    let offset = |q: &Sequence, c: usize| -> Vec<f64> {
        let own = mean_pose(&poses(&q.interaction.follower));
        let aligned = rigidly_aligned(own.view(), class_poses[c].view()).expect("same shape");
        (&aligned - &class_poses[c])
            .iter()
            .map(|&v| v as f64)
            .collect()
    };
    // Leader and follower bodies of every training take, for the body guess.
    let training_bodies: Vec<(Vec<f32>, Vec<f32>)> = split
        .train
        .iter()
        .map(|t| {
            (
                body(layout, &t.interaction.leader),
                body(layout, &t.interaction.follower),
            )
        })
        .collect();
    let body_neighbour_counts = [1, 3, 5, 10, 20];
    let lambdas = [10.0, 100.0, 1000.0, 10_000.0];
    let feature_sets: [(&str, Features); 2] = [
        (
            "the leader's static features (bone lengths, mean pose)",
            &static_features,
        ),
        (
            "the leader's placement in the sensor frame",
            &placement_features,
        ),
    ];
    let models: Vec<_> = feature_sets
        .iter()
        .map(|(name, features)| {
            let train: Vec<Sample> = split
                .train
                .iter()
                .filter_map(|q| index(q).map(|c| (features(q), offset(q, c))))
                .collect();
            (*name, *features, Ridge::fit(&train, &lambdas))
        })
        .collect();
    let training = models[0].2.samples;

    let mut rows: Vec<(String, Vec<f64>)> = Vec::new();
    let mut add = |name: String, value: f64| match rows.iter_mut().find(|r| r.0 == name) {
        Some(r) => r.1.push(value),
        None => rows.push((name, vec![value])),
    };
    // Per class: sequences, class mean pose, the follower's own static pose.
    let mut per_class: std::collections::BTreeMap<String, (usize, f64, f64)> = Default::default();
    let mut skipped = 0;
    for q in &split.test {
        let Some(c) = index(q) else {
            skipped += 1;
            continue;
        };
        let truth = poses(&q.interaction.follower);
        let lengths = body(layout, &q.interaction.follower);
        let (class_ame, own_ame) = (
            ame(class_poses[c].view(), &truth),
            ame(mean_pose(&truth).view(), &truth),
        );
        let entry = per_class.entry(classes[c].clone()).or_default();
        *entry = (entry.0 + 1, entry.1 + class_ame, entry.2 + own_ame);
        add("class mean pose".into(), class_ame);
        let own_body = with_bone_lengths(layout, &class_poses[c], &lengths);
        add(
            "class mean pose, follower's own bone lengths (oracle)".into(),
            ame(own_body.view(), &truth),
        );
        add("follower's own static pose (oracle)".into(), own_ame);
        add(
            "class median pose, follower's own bone lengths (oracle)".into(),
            ame(
                with_bone_lengths(layout, &class_medians[c], &lengths).view(),
                &truth,
            ),
        );
        let leader_body = body(layout, &q.interaction.leader);
        let mut by_leader_body: Vec<(f32, &Vec<f32>)> = training_bodies
            .iter()
            .map(|(leader, follower)| {
                let d = leader
                    .iter()
                    .zip(&leader_body)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f32>();
                (d, follower)
            })
            .collect();
        by_leader_body.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &k in &body_neighbour_counts {
            let guess: Vec<f32> = (0..layout.bones.len())
                .map(|j| median(by_leader_body.iter().take(k).map(|(_, f)| f[j]).collect()))
                .collect();
            add(
                format!(
                    "class median pose, bone lengths of the followers of the {k} takes nearest by the leader's body"
                ),
                ame(
                    with_bone_lengths(layout, &class_medians[c], &guess).view(),
                    &truth,
                ),
            );
        }
        add(
            "class median pose".into(),
            ame(class_medians[c].view(), &truth),
        );
        add(
            "class median pose, takes weighted equally".into(),
            ame(take_medians[c].view(), &truth),
        );
        for (bins, medians) in bin_counts.iter().zip(&time_medians) {
            let n = truth.len();
            let per_frame: f64 = truth
                .iter()
                .enumerate()
                .map(|(t, g)| {
                    ame(
                        medians[c][bin_of(t, n, *bins)].view(),
                        std::slice::from_ref(g),
                    )
                })
                .sum::<f64>()
                / n as f64;
            add(
                format!("class median pose in {bins} time slices"),
                per_frame,
            );
        }
        for (name, key_of) in &retrieval_keys {
            let takes = nearest(*key_of, &key_of(q), c);
            for &k in &neighbour_counts {
                let frames: Vec<_> = takes
                    .iter()
                    .take(k)
                    .flat_map(|t| poses(&t.interaction.follower))
                    .collect();
                add(
                    format!("median follower of the {k} takes of the class nearest by {name}"),
                    ame(median_pose(&frames).view(), &truth),
                );
            }
        }
        for (name, features, ridge) in &models {
            for (lambda, offset) in lambdas.iter().zip(ridge.predict(&features(q))) {
                let mut pose = class_poses[c].clone();
                pose.iter_mut()
                    .zip(offset)
                    .for_each(|(v, r)| *v += r as f32);
                add(
                    format!("class pose + ridge on {name}, λ = {lambda}"),
                    ame(pose.view(), &truth),
                );
            }
        }
    }
    println!(
        "{} test sequences ({skipped} of a class absent from training skipped), {} training",
        split.test.len() - skipped,
        training
    );
    println!("| static pose | whole-seq. AME (mm) |\n|---|---:|");
    for (name, v) in rows {
        println!(
            "| {name} | {:.1} |",
            v.iter().sum::<f64>() / v.len() as f64 * 1000.0
        );
    }
    println!(
        "\n| class | sequences | class mean pose | follower's own static pose (oracle) |\n|---|---:|---:|---:|"
    );
    for (class, (n, class_ame, own_ame)) in per_class {
        let mean = |v: f64| v / n as f64 * 1000.0;
        println!(
            "| {class} | {n} | {:.1} | {:.1} |",
            mean(class_ame),
            mean(own_ame)
        );
    }
    placement(&split.train, &split.test, layout);
}

/// Where a class-level predictor puts the follower: JME (unaligned MPJPE, mm) of the class's
/// plain mean follower, averaged in a frame fitted on the leader and placed back in the test
/// leader's frame — the window's first frame (the paper's normalisation), the leader's mean
/// over the window (`leadermeanfacing`), or each frame's own (what the eval's pose baselines
/// use). docs/model.md, "Normalisation".
fn placement(train: &[Sequence], test: &[Sequence], layout: &Layout) {
    /// The leader frame of every frame of a take.
    type Transforms<'a> = &'a dyn Fn(&Sequence) -> Vec<WindowTransform>;
    let per_window = |mode: Normalisation| {
        move |q: &Sequence| {
            let tr = fit_normalisation(layout, q.interaction.leader.view(), mode).expect("fits");
            vec![tr; q.interaction.frames()]
        }
    };
    let per_frame = |q: &Sequence| {
        let lead = &q.interaction.leader;
        (0..q.interaction.frames())
            .map(|t| {
                fit_normalisation(
                    layout,
                    lead.slice(s![t..t + 1, .., ..]),
                    Normalisation::FirstPersonFacing,
                )
                .expect("fits")
            })
            .collect()
    };
    let first = per_window(Normalisation::FirstPersonFacing);
    let mean = per_window(Normalisation::LeaderMeanFacing);
    let frames_of: [(&str, Transforms); 3] = [
        ("the leader's first frame (paper)", &first),
        ("the leader's mean over the window", &mean),
        ("the leader's current frame", &per_frame),
    ];
    println!("\n| class mean follower placed in | whole-seq. JME (mm) |\n|---|---:|");
    let frame = |m: &Array3<f32>, t: usize| m.slice(s![t..t + 1, .., ..]).to_owned();
    for (name, transforms) in frames_of {
        let mut sums: std::collections::BTreeMap<&str, (Array3<f32>, f32)> = Default::default();
        for q in train {
            let f = &q.interaction.follower;
            for (t, tr) in transforms(q).iter().enumerate() {
                let local = tr.to_normalised(frame(f, t).view()).expect("same shape");
                let entry = sums
                    .entry(q.interaction.action.as_str())
                    .or_insert_with(|| (Array3::zeros(local.raw_dim()), 0.0));
                entry.0 += &local;
                entry.1 += 1.0;
            }
        }
        let mut jme = Vec::new();
        for q in test {
            let Some((sum, n)) = sums.get(q.interaction.action.as_str()) else {
                continue;
            };
            let pose = sum / *n;
            let f = &q.interaction.follower;
            let per_frame: Vec<f64> = transforms(q)
                .iter()
                .enumerate()
                .map(|(t, tr)| {
                    let placed = tr.to_world(pose.view()).expect("same shape");
                    let d = &placed - &frame(f, t);
                    let sum: f32 = d
                        .outer_iter()
                        .flat_map(|p| p.outer_iter().map(|v| v.dot(&v).sqrt()).collect::<Vec<_>>())
                        .sum();
                    (sum / f.shape()[1] as f32) as f64
                })
                .collect();
            jme.push(per_frame.iter().sum::<f64>() / per_frame.len() as f64);
        }
        println!(
            "| {name} | {:.1} |",
            jme.iter().sum::<f64>() / jme.len() as f64 * 1000.0
        );
    }
}
