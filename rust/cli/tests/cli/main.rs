//! End-to-end tests of the `topoformer` binary: each test runs the built binary on takes,
//! takes folders and checkpoints it writes into a scratch folder of its own, and checks
//! what the commands write, print and exit with. The tests marked
//! `#[cfg(feature = "model")]` need the Burn model crate (the default `model` feature); the
//! ones that read the real SBU Kinect data skip it where it is absent (`common::sbu_root`).
//!
//! One module per command or concern; a test that spans commands is where its main
//! assertion is:
//!
//! - `data`: `convert`, `info`, `gli` and `metrics` on takes and checkpoints, the BVH
//!   readers, and takes folders of your own (protocols, `split.csv`, bad takes, notes).
//! - `train`: `train` and its options, `--resume`, forks (`--init-from`), `average` and
//!   `ensemble`.
//! - `eval`: `eval`'s arguments, checkpoints, tables and reports.
//! - `predict`: `predict`'s checkpoint, follower body and floor, frame rate, retargeting.
//! - `export`: `export-bvh`.
//! - `outputs`: outputs that are inputs, symbolic links and pipes, extensions, unwritable
//!   outputs, a closed stdout or stderr.
//! - `messages`: help, one-line errors, numbers out of range, the CLI's own terms.
//! - `helpers`: what the modules share (running the binary, scratch folders, sample takes
//!   and takes folders, a tiny `train`).
//!
//! It is one test binary, not one per module: each test binary links Burn.

#[path = "../../../core/tests/common/mod.rs"]
mod common;

mod helpers;

mod data;
mod eval;
mod export;
mod messages;
mod outputs;
mod predict;
mod train;
