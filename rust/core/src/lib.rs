//! TopoFormer core: everything that is not the neural network.
//!
//! - [`skeleton`]: layouts (joints, bones, the six GLI chains, mirror maps) as data.
//! - [`interaction`]: the one interchange type every reader returns.
//! - [`gli`]: Gauss linking integrals between chains.
//! - [`features`]: normalisation, srRPE distances and buckets, resampling.
//! - [`metrics`]: AME, JME and AIF (with per-frame, per-pair flags).
//! - [`datasets`]: readers for ExPI, CHI3D, SBU Kinect, BVH and the interchange format.
//! - [`body`]: bone lengths, and motion carried over to another body.
//! - [`floor`]: the floor a person stands on, and motion moved onto another's floor.
//! - [`retarget`]: ExPI and CHI3D motion in the Kinect-15 layout (for the shipped model).
//! - [`rig`]: bone rotations and root translation from joint positions.
//! - [`files`]: writing product files atomically, checking an output path before any work,
//!   the checkpoint `$TOPOFORMER_CHECKPOINT` names.
//! - [`error`]: the core's typed [`Error`] and [`Result`]; each message names the file and
//!   the place where it can.

pub mod body;
pub mod datasets;
pub mod error;
pub mod features;
pub mod files;
pub mod floor;
pub mod gli;
pub mod interaction;
pub mod metrics;
pub mod parallel;
pub mod retarget;
pub mod rig;
pub mod skeleton;

pub use error::{BvhFit, Error, Result};
pub use interaction::Interaction;
pub use skeleton::{Layout, LayoutId};
