//! Helpers shared by the integration tests that read the real SBU data.

use std::path::{Path, PathBuf};

/// The real SBU copy: `TOPOFORMER_SBU_DIR` or `<repo>/../shared/data/sbu-kinect`; `None`
/// (after saying why) where it is absent, so the calling test skips.
pub fn sbu_root() -> Option<PathBuf> {
    let dir = match std::env::var_os("TOPOFORMER_SBU_DIR") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/sbu-kinect"),
    };
    if dir.join("annotations.csv").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: real SBU Kinect data not found at {} (set TOPOFORMER_SBU_DIR)",
            dir.display()
        );
        None
    }
}
