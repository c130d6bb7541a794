//! Writing files so that a failure never leaves a half-written one: every product file
//! (interchange takes, GLB, checkpoints, training state) goes through [`write_atomic`].

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed, then
/// renamed over the target. Missing parent folders are created (`-o out/take/x.json`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_file_target(path)?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let name = path
        .file_name()
        .ok_or_else(|| Error::InvalidInput(format!("{} has no file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        unique_counter()
    ));
    // Errors name the file asked for: the temporary one is an implementation detail.
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
        file.write_all(bytes).map_err(|e| Error::io(path, e))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Refuses an output path that names a folder: an existing one, or one written with a
/// trailing separator (`-o out/`). Without this the rename fails with the system's inverted
/// "Not a directory" (the temporary file is named after `out`, not placed in it).
pub fn check_file_target(path: &Path) -> Result<()> {
    let text = path.as_os_str().to_string_lossy();
    if text.is_empty() {
        return Err(Error::InvalidInput("no output file given".into()));
    }
    if path.is_dir() {
        return Err(Error::InvalidInput(format!(
            "{} is a folder; give a file name",
            path.display()
        )));
    }
    if text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) {
        return Err(Error::InvalidInput(format!(
            "{} names a folder; give a file name",
            path.display()
        )));
    }
    Ok(())
}

/// A process-wide counter, so that two writers of one file in one process (threads) never
/// share a temporary name.
fn unique_counter() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    COUNTER.fetch_add(1, Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_as_output_is_refused_by_name() {
        let dir =
            std::env::temp_dir().join(format!("topoformer-core-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = write_atomic(&dir, b"x").unwrap_err().to_string();
        assert_eq!(
            err,
            format!("{} is a folder; give a file name", dir.display())
        );
        let slash = PathBuf::from(format!("{}/", dir.join("new").display()));
        let err = write_atomic(&slash, b"x").unwrap_err().to_string();
        assert!(err.ends_with("names a folder; give a file name"), "{err}");
        assert!(!dir.join("new").exists());
        write_atomic(&dir.join("file.txt"), b"x").unwrap();
        assert_eq!(std::fs::read(dir.join("file.txt")).unwrap(), b"x");
        let err = write_atomic(Path::new(""), b"x").unwrap_err().to_string();
        assert_eq!(err, "no output file given");
    }

    #[test]
    fn a_failed_write_names_the_file_asked_for() {
        // A folder where no file can be created (procfs), as an unwritable one would be.
        let err = write_atomic(Path::new("/proc/x.glb"), b"x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("/proc/x.glb"), "{err}");
        assert!(!err.contains(".tmp"), "the temporary file is named: {err}");
    }
}
