//! Host-side preparation of network inputs from an
//! [`Interaction`](topoformer_core::Interaction): normalisation into the
//! leader's body frame, per-frame features (pose + intra-person GLIs) and srRPE buckets.
//!
//! Normalisation and chain distances come from `topoformer_core::features` (the mode is the
//! configuration's `normalisation`); the per-frame-pair srRPE bucket is the model's own
//! interpretation (docs/model.md).

use ndarray::{s, Array2, Array3, ArrayView2, ArrayView3};
use topoformer_core::features::{fit_normalisation, min_chain_distances, WindowTransform};
use topoformer_core::skeleton::{Layout, INTRA_PAIRS};

use crate::config::{SrRpeParams, TopoFormerConfig};
use crate::error::{ModelError, Result};

/// The srRPE bucket of every frame pair `[T, T]`: `g(‖s_i − s_j‖)` where `s_t ∈ R^15` holds
/// frame t's minimum chain distances in millimetres (docs/model.md, "srRPE per frame pair").
pub fn srrpe_pair_buckets(distances: &Array2<f32>, params: &SrRpeParams) -> Array2<i64> {
    let t = distances.nrows();
    let mut out = Array2::zeros((t, t));
    for i in 0..t {
        for j in i..t {
            let d = (0..INTRA_PAIRS)
                .map(|k| ((distances[[i, k]] - distances[[j, k]]) * 1000.0).powi(2))
                .sum::<f32>()
                .sqrt();
            let b = params.index(d) as i64;
            out[[i, j]] = b;
            out[[j, i]] = b;
        }
    }
    out
}

/// One sequence ready for the network (all in the leader's body frame).
#[derive(Debug, Clone)]
pub struct Prepared {
    /// `[T, J·3 + 15]`: normalised leader pose, then its intra-person GLIs.
    pub features: Array2<f32>,
    /// `[T, T]` srRPE buckets; empty (`[0, 0]`) for a sequence longer than the model's
    /// `max_frames`, whose windows [`Prepared::crop`] gives their own (a whole long take's
    /// would need `T²` of memory: 2.6 GB for ten minutes at 30 fps).
    pub buckets: Array2<i64>,
    /// `[T, 15]` the leader's minimum chain distances (metres) the buckets are made of.
    pub distances: Array2<f32>,
    /// Normalised follower `[T, J·3]` (empty at inference).
    pub follower: Option<Array2<f32>>,
    /// The transform that normalised it (maps predictions back with `to_world`).
    pub transform: WindowTransform,
}

/// Normalises a leader (and optionally follower) motion the way `config` says and computes
/// the network inputs.
pub fn prepare(
    layout: &Layout,
    leader: ArrayView3<f32>,
    follower: Option<ArrayView3<f32>>,
    config: &TopoFormerConfig,
) -> Result<Prepared> {
    topoformer_core::interaction::check_motion(leader, layout.joint_count(), "leader")
        .map_err(ModelError::Core)?;
    let params = &config.encoder.srrpe;
    let transform = fit_normalisation(layout, leader, config.normalisation)?;
    let lead = transform.to_normalised(leader)?;
    let t = lead.shape()[0];
    let j = layout.joint_count();
    let gli = topoformer_core::gli::intra_gli(layout, lead.view()).map_err(ModelError::Core)?;
    let mut features = Array2::zeros((t, j * 3 + INTRA_PAIRS));
    features.slice_mut(s![.., ..j * 3]).assign(
        &lead
            .to_shape((t, j * 3))
            .map_err(|e| ModelError::Input(e.to_string()))?,
    );
    features.slice_mut(s![.., j * 3..]).assign(&gli);
    let distances = min_chain_distances(layout, lead.view())?;
    let buckets = if t <= config.max_frames {
        srrpe_pair_buckets(&distances, params)
    } else {
        Array2::zeros((0, 0))
    };
    let follower = match follower {
        Some(f) => {
            topoformer_core::interaction::check_motion(f, j, "follower")
                .map_err(ModelError::Core)?;
            if f.shape()[0] != t {
                return Err(ModelError::Input(format!(
                    "leader has {t} frames, follower {}",
                    f.shape()[0]
                )));
            }
            let n = transform.to_normalised(f)?;
            Some(
                n.to_shape((t, j * 3))
                    .map_err(|e| ModelError::Input(e.to_string()))?
                    .to_owned(),
            )
        }
        None => None,
    };
    Ok(Prepared {
        features,
        buckets,
        distances,
        follower,
        transform,
    })
}

impl Prepared {
    /// Frames `frames` (`start..end`) normalised as the predictor normalises the window
    /// `reference` (`start..end`, holding them) of the source motion: on the leader's frames
    /// of `reference` alone (docs/model.md, "Normalisation"). A `reference` of the whole
    /// sequence keeps the sequence's own normalisation (the crop is a copy of its rows).
    /// The GLIs and the srRPE buckets are kept: every normalisation is a rigid motion, which
    /// changes neither. The crop's `transform` maps back to this sequence's normalised frame,
    /// not to the world.
    pub fn crop(
        &self,
        layout: &Layout,
        config: &TopoFormerConfig,
        frames: (usize, usize),
        reference: (usize, usize),
    ) -> Result<Prepared> {
        let t = self.features.nrows();
        let ((start, end), (ref_start, ref_end)) = (frames, reference);
        if start >= end || ref_start > start || end > ref_end || ref_end > t {
            return Err(ModelError::Input(format!(
                "frames {start}..{end} normalised on frames {ref_start}..{ref_end} of a \
                 sequence of {t} frames"
            )));
        }
        let rows = s![start..end, ..];
        let distances = self.distances.slice(rows).to_owned();
        let buckets = if self.buckets.nrows() == t {
            self.buckets.slice(s![start..end, start..end]).to_owned()
        } else {
            srrpe_pair_buckets(&distances, &config.encoder.srrpe)
        };
        if (ref_start, ref_end) == (0, t) {
            return Ok(Prepared {
                features: self.features.slice(rows).to_owned(),
                buckets,
                distances,
                follower: self.follower.as_ref().map(|f| f.slice(rows).to_owned()),
                transform: self.transform.clone(),
            });
        }
        let j = layout.joint_count();
        let as_motion = |rows: ArrayView2<f32>| -> Result<Array3<f32>> {
            rows.slice(s![.., ..j * 3])
                .to_owned()
                .into_shape_with_order((rows.nrows(), j, 3))
                .map_err(|e| ModelError::Input(e.to_string()))
        };
        let transform = fit_normalisation(
            layout,
            as_motion(self.features.slice(s![ref_start..ref_end, ..]))?.view(),
            config.normalisation,
        )?;
        let renormalised = |rows: ArrayView2<f32>| -> Result<Array2<f32>> {
            let moved = transform.to_normalised(as_motion(rows)?.view())?;
            moved
                .into_shape_with_order((end - start, j * 3))
                .map_err(|e| ModelError::Input(e.to_string()))
        };
        let mut features = self.features.slice(rows).to_owned();
        features
            .slice_mut(s![.., ..j * 3])
            .assign(&renormalised(self.features.slice(rows))?);
        let follower = match &self.follower {
            Some(f) => Some(renormalised(f.slice(rows))?),
            None => None,
        };
        Ok(Prepared {
            features,
            buckets,
            distances,
            follower,
            transform,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topoformer_core::features::Normalisation;
    use topoformer_core::skeleton::KINECT15;

    fn pose() -> Array3<f32> {
        let mut m = Array3::zeros((2, 15, 3));
        for f in 0..2 {
            for j in 0..15 {
                m[[f, j, 0]] = (0.1 * j as f32 + 1.0) * (1.0 + 0.1 * f as f32);
                m[[f, j, 1]] = 0.05 * (j * j) as f32 - 2.0;
                m[[f, j, 2]] = 0.07 * j as f32 + f as f32 * 0.01;
            }
        }
        m
    }

    #[test]
    fn buckets_are_symmetric_with_zero_diagonal() {
        let m = pose();
        let d = min_chain_distances(&KINECT15, m.view()).unwrap();
        let b = srrpe_pair_buckets(&d, &SrRpeParams::default());
        assert_eq!(b[[0, 0]], 0);
        assert_eq!(b[[0, 1]], b[[1, 0]]);
        assert!(b[[0, 1]] > 0);
        assert!(b.iter().all(|&x| (0..=90).contains(&x)));
    }

    #[test]
    fn prepare_normalises_the_way_the_config_says() {
        let mut m = pose();
        // The leader walks 0.5 m along x in its second frame.
        m.slice_mut(ndarray::s![1, .., 0]).mapv_inplace(|x| x + 0.5);
        let mut config = TopoFormerConfig::tiny(15, 1);
        for mode in [
            Normalisation::FirstPersonFacing,
            Normalisation::LeaderMeanFacing,
        ] {
            config.normalisation = mode;
            let p = prepare(&KINECT15, m.view(), None, &config).unwrap();
            let want = fit_normalisation(&KINECT15, m.view(), mode).unwrap();
            assert_eq!(format!("{:?}", p.transform), format!("{want:?}"), "{mode}");
        }
    }

    /// A crop of a prepared sequence normalised on its own frames is what `prepare` makes of
    /// the same frames of the source; normalised on the whole sequence, a copy of its rows.
    #[test]
    fn a_crop_is_prepared_as_its_reference_window_alone() {
        let frames = 12;
        let mut leader = Array3::zeros((frames, 15, 3));
        let mut follower = Array3::zeros((frames, 15, 3));
        let base = pose();
        for f in 0..frames {
            // Both walk 0.2 m a frame along x and turn 0.1 rad a frame about z, and the
            // leader's joints rise by up to 4 cm a frame, each its own way.
            let (sin, cos) = (0.1 * f as f32).sin_cos();
            for j in 0..15 {
                let [x, y, z] = [0, 1, 2].map(|k| base[[0, j, k]]);
                let z = z + 0.01 * (f * (j % 5)) as f32;
                let (x, y) = (cos * x - sin * y + 0.2 * f as f32, sin * x + cos * y);
                leader
                    .slice_mut(ndarray::s![f, j, ..])
                    .assign(&ndarray::arr1(&[x, y, z]));
                follower
                    .slice_mut(ndarray::s![f, j, ..])
                    .assign(&ndarray::arr1(&[x + 1.0, y + 0.5 + 0.01 * j as f32, z]));
            }
        }
        let gap = |a: &Array2<f32>, b: &Array2<f32>| {
            a.iter()
                .zip(b.iter())
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max)
        };
        let mut config = TopoFormerConfig::tiny(15, 1);
        for mode in [
            Normalisation::LeaderMeanFacing,
            Normalisation::FirstPersonFacing,
        ] {
            config.normalisation = mode;
            let whole = prepare(&KINECT15, leader.view(), Some(follower.view()), &config).unwrap();
            // Frames 5..9 normalised on frames 4..10, and on the whole sequence.
            let crop = whole.crop(&KINECT15, &config, (5, 9), (4, 10)).unwrap();
            let reference = prepare(
                &KINECT15,
                leader.slice(ndarray::s![4..10, .., ..]),
                Some(follower.slice(ndarray::s![4..10, .., ..])),
                &config,
            )
            .unwrap();
            let rows = ndarray::s![1..5, ..];
            let want = reference.features.slice(rows).to_owned();
            assert!(gap(&crop.features, &want) < 1e-4, "{mode}");
            let want = reference.follower.as_ref().unwrap().slice(rows).to_owned();
            assert!(gap(crop.follower.as_ref().unwrap(), &want) < 1e-4, "{mode}");
            // The same up to rounding: the paper's alpha of 0.001 mm makes a bucket of
            // micrometre differences, which the two normalisations' float errors are.
            let buckets_gap = crop
                .buckets
                .iter()
                .zip(reference.buckets.slice(ndarray::s![1..5, 1..5]).iter())
                .map(|(a, b)| (a - b).abs())
                .max();
            assert!(buckets_gap <= Some(1), "{mode}: {buckets_gap:?}");
            let sliced = whole.features.slice(ndarray::s![5..9, ..]).to_owned();
            assert!(gap(&sliced, &crop.features) > 0.1, "{mode}");
            let same = whole.crop(&KINECT15, &config, (5, 9), (0, frames)).unwrap();
            assert_eq!(same.features, sliced, "{mode}");
            assert_eq!(same.buckets, whole.buckets.slice(ndarray::s![5..9, 5..9]));
        }
        // Longer than the model's window: no [T, T] buckets kept, a crop makes its own.
        let short = TopoFormerConfig {
            max_frames: 8,
            ..config.clone()
        };
        let long = prepare(&KINECT15, leader.view(), Some(follower.view()), &short).unwrap();
        assert_eq!(long.buckets.dim(), (0, 0));
        let crop = long.crop(&KINECT15, &short, (5, 9), (4, 10)).unwrap();
        let kept = prepare(&KINECT15, leader.view(), Some(follower.view()), &config).unwrap();
        let want = kept.crop(&KINECT15, &config, (5, 9), (4, 10)).unwrap();
        assert_eq!(crop.buckets, want.buckets);
        assert_eq!(crop.features, want.features);
        let whole = prepare(&KINECT15, leader.view(), None, &config).unwrap();
        for (frames, reference) in [((10, 13), (0, 12)), ((4, 8), (5, 8)), ((3, 3), (0, 12))] {
            assert!(
                matches!(
                    whole.crop(&KINECT15, &config, frames, reference),
                    Err(ModelError::Input(_))
                ),
                "{frames:?} in {reference:?}"
            );
        }
    }

    #[test]
    fn prepare_round_trips_the_follower_frame() {
        let m = pose();
        let config = TopoFormerConfig::tiny(15, 1);
        let p = prepare(&KINECT15, m.view(), Some(m.view()), &config).unwrap();
        assert_eq!(p.features.dim(), (2, 15 * 3 + 15));
        let f = p
            .follower
            .unwrap()
            .into_shape_with_order((2, 15, 3))
            .unwrap();
        let back = p.transform.to_world(f.view()).unwrap();
        for (a, b) in m.iter().zip(back.iter()) {
            assert!((a - b).abs() < 1e-4);
        }
    }
}
