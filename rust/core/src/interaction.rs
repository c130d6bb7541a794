//! The one interchange type: every reader returns an [`Interaction`], everything downstream
//! takes one.

use ndarray::{Array3, ArrayView3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::skeleton::{Layout, LayoutId};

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
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::InvalidInput(format!(
                "frame rate must be positive, got {}",
                self.fps
            )));
        }
        Ok(())
    }
}

/// Checks that `motion` is `[T, joints, 3]` with `T >= 1` and only finite values.
pub fn check_motion(motion: ArrayView3<f32>, joints: usize, what: &str) -> Result<()> {
    let shape = motion.shape();
    if shape[0] == 0 || shape[1] != joints || shape[2] != 3 {
        return Err(Error::Shape(format!(
            "{what} must be [T>=1, {joints}, 3], got {shape:?}"
        )));
    }
    if let Some(pos) = motion.iter().position(|v| !v.is_finite()) {
        let (t, j) = (pos / (3 * joints), (pos / 3) % joints);
        return Err(Error::NonFinite(format!("{what} at frame {t}, joint {j}")));
    }
    Ok(())
}
