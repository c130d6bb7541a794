//! Host-side preparation of network inputs from an
//! [`Interaction`](topoformer_core::Interaction): normalisation into the
//! leader's body frame, per-frame features (pose + intra-person GLIs) and srRPE buckets.
//!
//! Normalisation and chain distances come from `topoformer_core::features` (the mode is the
//! configuration's `normalisation`); the per-frame-pair srRPE bucket is the model's own
//! interpretation (docs/model.md).

use ndarray::{s, Array2, ArrayView3};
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
    /// `[T, T]` srRPE buckets.
    pub buckets: Array2<i64>,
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
    let buckets = srrpe_pair_buckets(&min_chain_distances(layout, lead.view())?, params);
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
        follower,
        transform,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;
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
