//! The one interchange type: every reader returns an [`Interaction`], everything downstream
//! takes one.

use ndarray::{Array3, ArrayView3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::skeleton::{Layout, LayoutId};

/// Highest frame rate an interaction may have. Capture systems run at a few hundred fps at
/// most; a larger value is a unit mistake (a frame time read as a rate) and would make the
/// glTF timeline and resampling meaningless, so it is refused where rates enter.
pub const MAX_FPS: f32 = 10_000.0;

/// Lowest frame rate an interaction may have: one frame every 100 s. Even a time-lapse
/// capture is far faster; a lower value is a mistake (a frame time of milliseconds read as
/// seconds, a rate of 1e-9), and it gives a glTF timeline of centuries and resamplings of
/// billions of frames, so it is refused where rates enter, as [`MAX_FPS`] is.
pub const MIN_FPS: f32 = 0.01;

/// Largest coordinate magnitude (metres) a motion may have. Any capture volume is far
/// smaller; beyond it the squares in bone lengths, rotations and distances overflow `f32`
/// (1e30 m gives inf and NaN), so such input is refused up front, naming frame and joint,
/// instead of giving non-finite results (docs/formats.md).
pub const MAX_COORDINATE_M: f32 = 1e6;

/// How the `source` of every interaction whose follower TopoFormer predicted begins (the
/// CLI's `predict`, the headless scripts' `prediction.json`), so that such a file copied
/// into a takes folder is not taken for a capture unnoticed ([`is_predicted_source`]).
pub const PREDICTED_SOURCE: &str = "predicted by TopoFormer";

/// Whether `source` says the follower was predicted ([`PREDICTED_SOURCE`]).
pub fn is_predicted_source(source: &str) -> bool {
    source.starts_with(PREDICTED_SOURCE)
}

/// A two-person motion: leader and follower as `[T, J, 3]` arrays in metres, in the canonical
/// right-handed Z-up frame, sampled at `fps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interaction {
    pub layout: LayoutId,
    pub fps: f32,
    /// Interaction class label (e.g. `handshake`, `05-shaking-hands`); empty when unknown.
    pub action: String,
    /// Where the motion came from (a path, a dataset id, `synthetic`, …).
    pub source: String,
    pub leader: Array3<f32>,
    pub follower: Array3<f32>,
}

impl Interaction {
    /// Builds an interaction after checking shapes, frame rate and finiteness.
    pub fn new(
        layout: LayoutId,
        fps: f32,
        action: impl Into<String>,
        source: impl Into<String>,
        leader: Array3<f32>,
        follower: Array3<f32>,
    ) -> Result<Self> {
        let interaction = Interaction {
            layout,
            fps,
            action: action.into(),
            source: source.into(),
            leader,
            follower,
        };
        interaction.validate()?;
        Ok(interaction)
    }

    pub fn layout(&self) -> &'static Layout {
        self.layout.layout()
    }

    pub fn frames(&self) -> usize {
        self.leader.shape()[0]
    }

    /// The same interaction seen in a mirror: every point reflected in the world's x = 0
    /// plane and each joint swapped with its left/right counterpart (`Layout::mirror`), so
    /// labels stay anatomical (a right-hand handshake becomes a left-hand one). Used to
    /// augment training data; the reflection commutes with the body-frame normalisation.
    pub fn mirrored(&self) -> Interaction {
        let mirror = self.layout().mirror;
        let reflect = |motion: &Array3<f32>| {
            let mut out = motion.clone();
            for (joint, &source) in mirror.iter().enumerate() {
                for t in 0..motion.shape()[0] {
                    out[[t, joint, 0]] = -motion[[t, source, 0]];
                    out[[t, joint, 1]] = motion[[t, source, 1]];
                    out[[t, joint, 2]] = motion[[t, source, 2]];
                }
            }
            out
        };
        Interaction {
            leader: reflect(&self.leader),
            follower: reflect(&self.follower),
            source: format!("{} (mirrored)", self.source),
            ..self.clone()
        }
    }

    /// The same interaction with the two people's roles exchanged: the follower leads and
    /// the leader follows. For classes where who acts first is close to arbitrary (shaking
    /// hands, exchanging an object), this is another equally valid training example; it
    /// is used to augment training data (docs/model.md, "Augmentation by role swapping").
    pub fn role_swapped(&self) -> Interaction {
        Interaction {
            leader: self.follower.clone(),
            follower: self.leader.clone(),
            source: format!("{} (roles swapped)", self.source),
            ..self.clone()
        }
    }

    /// Checks the invariants every consumer relies on.
    pub fn validate(&self) -> Result<()> {
        let joints = self.layout().joint_count();
        check_motion(self.leader.view(), joints, "leader")?;
        check_motion(self.follower.view(), joints, "follower")?;
        if self.leader.shape()[0] != self.follower.shape()[0] {
            return Err(Error::Shape(format!(
                "leader has {} frames, follower {}",
                self.leader.shape()[0],
                self.follower.shape()[0]
            )));
        }
        check_fps(self.fps, "the interaction's")
    }
}

/// Whether `fps` is a usable frame rate: within [`MIN_FPS`]–[`MAX_FPS`] (so finite and
/// positive).
pub fn is_usable_fps(fps: f32) -> bool {
    (MIN_FPS..=MAX_FPS).contains(&fps)
}

/// Checks that `fps` is a usable frame rate ([`is_usable_fps`]). `what` says whose rate it
/// is (`"source"`, `"the interaction's"`).
pub fn check_fps(fps: f32, what: &str) -> Result<()> {
    if is_usable_fps(fps) {
        Ok(())
    } else {
        Err(Error::InvalidInput(format!(
            "{what} frame rate must be positive, at least {MIN_FPS} and at most {MAX_FPS} \
             fps, got {fps}"
        )))
    }
}

/// Whether motion at `fps` must be resampled to be at `rate` (a model's): `fps` checked
/// as a frame rate ([`check_fps`], `what` saying whose), then compared by the takes' rule
/// ([`crate::datasets::protocol::same_frame_rate`]: a rounded frame time's 15.0001 fps is
/// 15; NTSC's 29.97 is not 30). An infinite or NaN rate is an error here, not "the same".
pub fn needs_resampling(fps: f32, rate: f32, what: &str) -> Result<bool> {
    check_fps(fps, what)?;
    Ok(!crate::datasets::protocol::same_frame_rate(fps, rate))
}

/// Checks that `motion` is `[T, joints, 3]` with `T >= 1` and only finite values within
/// ±[`MAX_COORDINATE_M`].
pub fn check_motion(motion: ArrayView3<f32>, joints: usize, what: &str) -> Result<()> {
    let shape = motion.shape();
    if shape[0] == 0 || shape[1] != joints || shape[2] != 3 {
        return Err(Error::Shape(format!(
            "{what} must be [T>=1, {joints}, 3], got {shape:?}"
        )));
    }
    // One pass for both checks (infinities are beyond the bound too); the index is in the
    // iteration order, which is the logical [t, j, c] order whatever the memory layout.
    if let Some((pos, &v)) = motion
        .iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || v.abs() > MAX_COORDINATE_M)
    {
        let (t, j) = (pos / (3 * joints), (pos / 3) % joints);
        if !v.is_finite() {
            return Err(Error::NonFinite(format!("{what} at frame {t}, joint {j}")));
        }
        return Err(Error::InvalidInput(format!(
            "{what} at frame {t}, joint {j}: coordinate {v:e} m is beyond ±{MAX_COORDINATE_M:e} m \
             (positions must be in metres)"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(frames: usize, joints: usize) -> Array3<f32> {
        Array3::from_elem((frames, joints, 3), 0.5)
    }

    /// Coordinates around 1e30 used to reach bone lengths, rotations and the glTF writer and
    /// come out as inf/NaN; now they are refused at the boundary, naming frame and joint.
    #[test]
    fn coordinates_beyond_the_bound_are_refused_with_frame_and_joint() {
        let mut m = still(4, 15);
        assert!(check_motion(m.view(), 15, "leader").is_ok());
        m[[2, 7, 1]] = MAX_COORDINATE_M;
        assert!(
            check_motion(m.view(), 15, "leader").is_ok(),
            "the bound itself is fine"
        );
        m[[2, 7, 1]] = -1e30;
        let err = check_motion(m.view(), 15, "leader").unwrap_err();
        assert!(matches!(err, Error::InvalidInput(_)), "{err:?}");
        let msg = err.to_string();
        assert!(
            msg.starts_with("leader at frame 2, joint 7: coordinate -1e30 m is beyond ±1e6 m"),
            "{msg}"
        );
        // A non-finite value keeps its own error, at the first offending place.
        m[[1, 3, 0]] = f32::NAN;
        let err = check_motion(m.view(), 15, "leader").unwrap_err();
        assert_eq!(
            err.to_string(),
            "non-finite value in leader at frame 1, joint 3"
        );
        // The order of the check is logical, whatever the memory layout (a transposed view).
        let mut t = still(3, 15);
        t[[2, 0, 0]] = 1e7;
        let fortran = t.t().to_owned();
        let back = fortran.t();
        let msg = check_motion(back, 15, "m").unwrap_err().to_string();
        assert!(msg.starts_with("m at frame 2, joint 0:"), "{msg}");
    }

    #[test]
    fn swapping_roles_exchanges_the_people_and_nothing_else() {
        let leader = Array3::from_shape_fn((3, 15, 3), |(t, j, c)| (t + j + c) as f32 * 0.01);
        let follower = leader.mapv(|v| v + 1.0);
        let take = Interaction::new(
            LayoutId::Kinect15,
            15.0,
            "05",
            "s01s02/05/001",
            leader.clone(),
            follower.clone(),
        )
        .unwrap();
        let swapped = take.role_swapped();
        swapped.validate().unwrap();
        assert_eq!(swapped.leader, follower);
        assert_eq!(swapped.follower, leader);
        assert_eq!((swapped.layout, swapped.fps), (take.layout, take.fps));
        assert_eq!(swapped.action, "05");
        assert_eq!(swapped.source, "s01s02/05/001 (roles swapped)");
        let back = swapped.role_swapped();
        assert_eq!((back.leader, back.follower), (take.leader, take.follower));
    }

    #[test]
    fn frame_rates_must_lie_in_the_supported_range() {
        for fps in [MIN_FPS, 0.5, 15.0, MAX_FPS] {
            assert!(check_fps(fps, "the").is_ok(), "{fps}");
        }
        // QA s25 review #11: 1e-9 fps was accepted (a BVH Frame Time of 1e9 s, a glTF of
        // animation times near 1e31 s); one frame in more than 100 s is refused.
        for fps in [
            0.0,
            -1.0,
            f32::NAN,
            f32::INFINITY,
            10_000.5,
            1e9,
            1e-9,
            1e-7,
            0.0099,
        ] {
            let err = check_fps(fps, "target").unwrap_err().to_string();
            assert!(
                err.starts_with(
                    "target frame rate must be positive, at least 0.01 and at most 10000 fps"
                ),
                "{err}"
            );
        }
        let err = Interaction::new(LayoutId::Kinect15, 2e4, "", "", still(2, 15), still(2, 15))
            .unwrap_err()
            .to_string();
        assert!(err.contains("at most 10000 fps, got 20000"), "{err}");
    }
}
