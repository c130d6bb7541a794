//! Writing files so that a failure never leaves a half-written one: every product file
//! (interchange takes, GLB, checkpoints, training state, the CLI's outputs) goes through
//! [`write_atomic`].

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed, then
/// renamed over the target. Missing parent folders are created (`-o out/take/x.json`).
///
/// The rename would replace whatever `path` names, so two kinds of target are treated
/// apart: a symbolic link is followed, and the real file it names is the one written
/// (atomically, beside it), so the link stays a link; an existing target that is not a
/// regular file (a named pipe, `/dev/null`, `/dev/stdout`'s terminal) is opened and written
/// directly, since replacing it with a plain file would break it for everyone else, and
/// such a target has no "half-written" state to protect anyway.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let real = match target_of(path)? {
        Target::InPlace(real) => return write_in_place(path, &real, bytes),
        Target::Replace(real) => real,
    };
    let dir = match real.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let name = real
        .file_name()
        .ok_or_else(|| Error::InvalidInput(format!("{} has no file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        unique_counter()
    ));
    // A process stopped by a signal while writing removes it first (the CLI's handler,
    // [`remove_in_flight_temporaries`]); one killed outright leaves it to the next write of
    // this file, which removes it once its writer is known to be gone.
    remove_dead_writers_temporaries(&dir, &name.to_string_lossy());
    let _in_flight = InFlight::register(&tmp);
    // Errors name the file asked for: the temporary one is an implementation detail.
    let result = (|| {
        // The folder is named too: `/proc/x.json: No such file or directory` does not say
        // that it is `/proc` that takes no new file.
        let mut file = std::fs::File::create(&tmp).map_err(|e| {
            let why = format!("cannot write a file in {}: {e}", dir.display());
            Error::io(path, std::io::Error::new(e.kind(), why))
        })?;
        file.write_all(bytes).map_err(|e| Error::io(path, e))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        drop(file);
        std::fs::rename(&tmp, &real).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// How [`write_atomic`] writes a path: which file, and whether by rename or in place.
#[derive(Debug, PartialEq, Eq)]
enum Target {
    /// A regular file, or none yet: written beside and renamed over.
    Replace(PathBuf),
    /// An existing pipe or device: opened and written directly.
    InPlace(PathBuf),
}

/// Decides [`Target`] for `path`, following symbolic links, before anything is written.
fn target_of(path: &Path) -> Result<Target> {
    check_file_target(path)?;
    // A pipe or device, also through links, is opened by the path as given: the kernel
    // follows `/dev/stdout` → `/proc/self/fd/1` → `pipe:[…]`, whose "target" is no path
    // that `resolve_links` could follow.
    if is_stream(path) {
        return Ok(Target::InPlace(path.to_path_buf()));
    }
    let real = resolve_links(path)?;
    if real != path {
        // The link may name a folder: refuse that as the path itself would be.
        check_file_target(&real).map_err(|_| {
            Error::InvalidInput(format!(
                "{} is a link to the folder {}; give a file name",
                path.display(),
                real.display()
            ))
        })?;
    }
    Ok(match std::fs::metadata(&real) {
        Ok(meta) if !meta.is_file() => Target::InPlace(real),
        _ => Target::Replace(real),
    })
}

/// Whether `a` and `b` are one existing file: the same device and inode on Unix, so that
/// symbolic and hard links and `./x` against `x` all count; canonical paths elsewhere.
/// `false` when either cannot be read (the reading that follows names that error).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// Whether `path` is a stream to write into rather than a file to replace: an existing
/// pipe, socket or device (links followed), or an open file descriptor named through
/// `/dev/stdout`, `/dev/fd/N` or `/proc/<pid>/fd/N`, whatever it is open on (`-o
/// /dev/stdout > out.json` must write into the shell's `out.json`, appending as `>>` asks,
/// not replace it under the shell). Such an output has no name to be read back by, so
/// callers need not check its extension.
pub fn is_stream(path: &Path) -> bool {
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return true;
    }
    // Walk the chain of links (bounded as `resolve_links` is) looking for a descriptor.
    let mut current = path.to_path_buf();
    for _ in 0..40 {
        if is_descriptor_path(&current) {
            return true;
        }
        match std::fs::read_link(&current) {
            Ok(target) => {
                current = match current.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            Err(_) => return false,
        }
    }
    false
}

/// `/dev/fd/N` or `/proc/<anything>/fd/N`: a link the kernel resolves to an open descriptor.
fn is_descriptor_path(path: &Path) -> bool {
    let Some(dir) = path.parent() else {
        return false;
    };
    dir == Path::new("/dev/fd")
        || (dir.file_name().is_some_and(|n| n == "fd") && dir.starts_with("/proc"))
}

/// Writes into a stream ([`is_stream`]) without a temporary file: appending (a descriptor
/// open on a regular file is reopened at offset 0 otherwise, overwriting what `>>` keeps;
/// pipes and devices do not care), no truncation and no `sync_all`, which pipes and
/// terminals refuse.
fn write_in_place(asked: &Path, real: &Path, bytes: &[u8]) -> Result<()> {
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(real)
        .map_err(|e| Error::io(asked, e))?;
    file.write_all(bytes).map_err(|e| Error::io(asked, e))?;
    file.flush().map_err(|e| Error::io(asked, e))
}

/// Follows `path` through symbolic links (a chain of them, and dangling ones, whose target
/// is then created) to the path that is not a link. Relative link targets are relative to
/// the link's own folder. `canonicalize` is not used because it fails on a dangling link
/// and would rewrite the parent folders, which the error messages should keep as given.
fn resolve_links(path: &Path) -> Result<PathBuf> {
    // The system's own limit on a chain (Linux's MAXSYMLINKS), so a loop ends in an error.
    const MAX_LINKS: usize = 40;
    let mut current = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::symlink_metadata(&current) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let target = std::fs::read_link(&current).map_err(|e| Error::io(path, e))?;
                current = match current.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            _ => return Ok(current),
        }
    }
    Err(Error::InvalidInput(format!(
        "{}: too many levels of symbolic links",
        path.display()
    )))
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
    check_parent_folders(path)
}

/// Refuses an output under a file: its missing folders can be created only when the nearest
/// one that exists is a folder. Checked by [`check_file_target`], so every front end says it
/// the same way, before any work ("File exists (os error 17)" from `create_dir_all` named
/// the file but not the problem).
pub fn check_parent_folders(path: &Path) -> Result<()> {
    let existing = nearest_existing_parent(path);
    if existing.is_dir() {
        Ok(())
    } else {
        Err(Error::UnderFile {
            path: path.to_path_buf(),
            file: existing.to_path_buf(),
        })
    }
}

/// Where `path` lies under `folder` (or is `folder` itself: an empty path), relative to
/// it; `None` when it lies elsewhere or `folder` does not exist. Both are resolved as the
/// file system sees them (links followed, `.` and `..` resolved) as far as they exist, so
/// `./x` from inside the folder, a link into it and a path whose last folders do not exist
/// yet (an output about to be written there) all count.
pub fn relative_inside(folder: &Path, path: &Path) -> Option<PathBuf> {
    let folder = folder.canonicalize().ok()?;
    let mut missing = Vec::new();
    let mut at = path;
    let resolved = loop {
        let here = if at.as_os_str().is_empty() {
            Path::new(".")
        } else {
            at
        };
        if let Ok(real) = here.canonicalize() {
            break real;
        }
        // A missing `..` cannot be resolved without its folder: not known to be inside.
        missing.push(at.file_name()?);
        at = at.parent()?;
    };
    let whole = missing.iter().rev().fold(resolved, |p, name| p.join(name));
    whole.strip_prefix(&folder).ok().map(Path::to_path_buf)
}

/// The nearest of `path`'s parents that exists (`.` for a bare relative name): where the
/// folders an output needs would be created.
pub fn nearest_existing_parent(path: &Path) -> &Path {
    let here = Path::new(".");
    path.ancestors()
        .skip(1)
        .map(|a| if a.as_os_str().is_empty() { here } else { a })
        .find(|a| a.exists())
        .unwrap_or(here)
}

/// Removes the temporary files that [`write_atomic`] left in `dir` when a process other
/// than this one was killed while writing (`.NAME.tmp-PID-N`, hidden, and as large as the
/// file they were to become: a killed training run's can be a hundred megabytes): those
/// of the file `name` only, or every one in `dir` when `name` is `None` (a folder only one
/// writer uses, such as a training run's resume state). Returns how many it removed; a
/// file that cannot be removed is left.
pub fn remove_stale_temporaries(dir: &Path, name: Option<&str>) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let own = u64::from(std::process::id());
    let mut removed = 0;
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some((target, pid)) = file.to_str().and_then(temporary_file) else {
            continue;
        };
        if pid == own || name.is_some_and(|w| w != target) {
            continue;
        }
        if entry.file_type().is_ok_and(|t| t.is_file())
            && std::fs::remove_file(entry.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// The temporary files of the writes under way in this process.
static IN_FLIGHT: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// A temporary file listed in [`IN_FLIGHT`] while its write is under way.
struct InFlight(PathBuf);

impl InFlight {
    fn register(tmp: &Path) -> InFlight {
        in_flight().push(tmp.to_path_buf());
        InFlight(tmp.to_path_buf())
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        let mut list = in_flight();
        if let Some(i) = list.iter().position(|p| p == &self.0) {
            list.swap_remove(i);
        }
    }
}

/// The list, also when a thread panicked holding it (a list of paths cannot be left
/// inconsistent by a push or a removal).
fn in_flight() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    IN_FLIGHT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes the temporary files of the [`write_atomic`] calls under way in this process,
/// for a handler of a terminating signal (SIGINT, SIGTERM, SIGHUP: Ctrl-C, a job's time
/// limit, a closed terminal) that ends the process next: the targets stay as they were,
/// and no hidden half-written file is left beside them. Returns how many it removed.
pub fn remove_in_flight_temporaries() -> usize {
    let list = in_flight();
    list.iter()
        .filter(|tmp| std::fs::remove_file(tmp).is_ok())
        .count()
}

/// Removes the temporary files of `name` in `dir` whose writer process no longer exists
/// (killed outright, SIGKILL or a power cut, while writing). Only where the process table
/// can be read (`/proc`, Linux): elsewhere a live writer cannot be told from a dead one,
/// and its file is left.
fn remove_dead_writers_temporaries(dir: &Path, name: &str) {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some((target, pid)) = file.to_str().and_then(temporary_file) else {
            continue;
        };
        if target != name {
            continue;
        }
        if !proc.join(pid.to_string()).exists() && entry.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The target's name and the writer's process id when `file` is a temporary file of
/// [`write_atomic`] (`.NAME.tmp-PID-N`).
fn temporary_file(file: &str) -> Option<(&str, u64)> {
    let (target, suffix) = file.strip_prefix('.')?.rsplit_once(".tmp-")?;
    let (pid, n) = suffix.split_once('-')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !(digits(pid) && digits(n)) {
        return None;
    }
    Some((target, pid.parse().ok()?))
}

/// A process-wide counter, so that two writers of one file in one process (threads) never
/// share a temporary name.
fn unique_counter() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    COUNTER.fetch_add(1, Ordering::Relaxed)
}

/// The environment variable naming the default checkpoint (CLI `predict`, Python
/// `default_checkpoint()`).
pub const CHECKPOINT_ENV: &str = "TOPOFORMER_CHECKPOINT";

/// The checkpoint `$TOPOFORMER_CHECKPOINT` names: `None` when it is unset or empty (an empty
/// value is how a script clears it, `TOPOFORMER_CHECKPOINT= cmd`), an error quoting the
/// value when it names no file.
pub fn checkpoint_from_env() -> Result<Option<PathBuf>> {
    let Some(value) = std::env::var_os(CHECKPOINT_ENV).filter(|v| !v.is_empty()) else {
        return Ok(None);
    };
    let path = PathBuf::from(value);
    if !path.is_file() {
        return Err(Error::InvalidInput(format!(
            "{CHECKPOINT_ENV} is set to '{}', which is not a file",
            path.display()
        )));
    }
    Ok(Some(path))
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

    #[cfg(unix)]
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "topoformer-core-files-{name}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// A killed writer's temporary file of the same output goes at the next write, once
    /// its process is gone; a live writer's (this process, pid 1), another output's and a
    /// file that only looks alike stay.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_dead_writers_temporary_file_goes_at_the_next_write() {
        let dir = scratch("dead-writer");
        // A pid above the kernel's maximum (4 194 304) belongs to no process.
        let dead = dir.join(".out.glb.tmp-9999999-0");
        let kept = [
            format!(".out.glb.tmp-{}-7", std::process::id()),
            ".out.glb.tmp-1-0".to_string(),
            ".other.glb.tmp-9999999-0".to_string(),
            ".out.glb.tmp-x-0".to_string(),
        ];
        std::fs::write(&dead, b"half").unwrap();
        for name in &kept {
            std::fs::write(dir.join(name), b"half").unwrap();
        }
        write_atomic(&dir.join("out.glb"), b"whole").unwrap();
        assert!(!dead.exists());
        for name in &kept {
            assert!(dir.join(name).exists(), "{name} was removed");
        }
        assert_eq!(std::fs::read(dir.join("out.glb")).unwrap(), b"whole");
        assert_eq!(temporary_file(".out.glb.tmp-12-3"), Some(("out.glb", 12)));
        assert_eq!(temporary_file(".out.glb.tmp-+12-3"), None);
        assert_eq!(temporary_file(".out.glb.tmp-12-"), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// What a signal handler removes: the temporary files of the writes under way, listed
    /// only while they are. (Removing them is the CLI's test, in a process of its own: here
    /// it would remove the other tests' files too.)
    #[test]
    fn the_writes_under_way_are_listed_for_a_signal_handler() {
        let tmp = PathBuf::from("/nowhere/.x.tmp-1-0");
        {
            let _writing = InFlight::register(&tmp);
            assert!(in_flight().contains(&tmp));
        }
        assert!(!in_flight().contains(&tmp));
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_stays_a_link_and_its_file_is_written() {
        let dir = scratch("link");
        std::fs::create_dir_all(dir.join("real")).unwrap();
        std::fs::write(dir.join("real/out.csv"), b"old").unwrap();
        // A relative target, resolved against the link's folder, not the working one.
        std::os::unix::fs::symlink("real/out.csv", dir.join("link.csv")).unwrap();
        write_atomic(&dir.join("link.csv"), b"new").unwrap();
        let meta = std::fs::symlink_metadata(dir.join("link.csv")).unwrap();
        assert!(meta.file_type().is_symlink(), "the link was replaced");
        assert_eq!(std::fs::read(dir.join("real/out.csv")).unwrap(), b"new");
        // No temporary file is left beside either.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
        assert_eq!(std::fs::read_dir(dir.join("real")).unwrap().count(), 1);
        // A dangling link: its target is created, the link kept.
        std::os::unix::fs::symlink(dir.join("made.csv"), dir.join("dangling.csv")).unwrap();
        write_atomic(&dir.join("dangling.csv"), b"made").unwrap();
        assert!(std::fs::symlink_metadata(dir.join("dangling.csv"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(dir.join("made.csv")).unwrap(), b"made");
        // A link loop ends in an error naming the file asked for.
        std::os::unix::fs::symlink(dir.join("b"), dir.join("a")).unwrap();
        std::os::unix::fs::symlink(dir.join("a"), dir.join("b")).unwrap();
        let err = write_atomic(&dir.join("a"), b"x").unwrap_err().to_string();
        assert!(err.contains("too many levels of symbolic links"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_named_pipe_is_written_into_not_replaced() {
        use std::io::Read;
        use std::os::unix::ffi::OsStrExt;
        use std::os::unix::fs::FileTypeExt;
        let dir = scratch("fifo");
        let fifo = dir.join("pipe");
        let c = std::ffi::CString::new(fifo.as_os_str().as_bytes()).unwrap();
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // The reader must open the pipe for the writer's open to return.
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || {
                let mut text = Vec::new();
                std::fs::File::open(&fifo)
                    .unwrap()
                    .read_to_end(&mut text)
                    .unwrap();
                text
            })
        };
        write_atomic(&fifo, b"through the pipe").unwrap();
        assert_eq!(reader.join().unwrap(), b"through the pipe");
        let meta = std::fs::symlink_metadata(&fifo).unwrap();
        assert!(meta.file_type().is_fifo(), "the pipe was replaced");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_descriptor_link_as_dev_stdout_is_written_into_not_replaced() {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::MetadataExt;
        let dir = scratch("proc-fd");
        // A file open for appending, named through /proc/self/fd as `/dev/stdout` names
        // the shell's `>> log.json`: the output goes into that very file, after its text.
        let log = dir.join("log.json");
        std::fs::write(&log, b"kept;").unwrap();
        let inode = std::fs::metadata(&log).unwrap().ino();
        let open = std::fs::OpenOptions::new().append(true).open(&log).unwrap();
        let fd = Path::new("/proc/self/fd").join(open.as_raw_fd().to_string());
        if !fd.exists() {
            return;
        }
        let link = dir.join("stdout");
        std::os::unix::fs::symlink(&fd, &link).unwrap();
        assert!(is_stream(&link) && is_stream(&fd));
        write_atomic(&link, b"written").unwrap();
        drop(open);
        assert_eq!(std::fs::read(&log).unwrap(), b"kept;written");
        assert_eq!(
            std::fs::metadata(&log).unwrap().ino(),
            inode,
            "the file was replaced"
        );
        assert!(!is_stream(&log));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn dev_null_stays_a_character_device() {
        use std::os::unix::fs::FileTypeExt;
        // If /dev/null is not a character device here, the test does not write to it.
        let null = Path::new("/dev/null");
        let before = std::fs::metadata(null).unwrap();
        if !before.file_type().is_char_device() {
            return;
        }
        // The decision is checked first, so that a regression fails here rather than
        // replacing the system's /dev/null (tests may run as root).
        assert_eq!(
            target_of(null).unwrap(),
            Target::InPlace(null.to_path_buf())
        );
        write_atomic(null, b"discarded").unwrap();
        let after = std::fs::symlink_metadata(null).unwrap();
        assert!(after.file_type().is_char_device(), "/dev/null was replaced");
    }

    /// A path is inside a folder however it is spelled, and whether or not its last
    /// folders exist yet; a sibling whose name begins like the folder's is not.
    #[cfg(unix)]
    #[test]
    fn a_path_inside_a_folder_is_found_however_it_is_spelled() {
        let dir = scratch("inside");
        let data = dir.join("data");
        std::fs::create_dir_all(data.join("s01")).unwrap();
        std::fs::create_dir_all(dir.join("data-2")).unwrap();
        std::os::unix::fs::symlink(&data, dir.join("link")).unwrap();
        let inside = |p: PathBuf| relative_inside(&data, &p);
        assert_eq!(inside(data.clone()), Some(PathBuf::new()));
        assert_eq!(
            inside(data.join("s01/new/deeper")),
            Some(PathBuf::from("s01/new/deeper"))
        );
        assert_eq!(
            inside(dir.join("data-2/../data/x")),
            Some(PathBuf::from("x"))
        );
        assert_eq!(inside(dir.join("link/s01")), Some(PathBuf::from("s01")));
        assert_eq!(inside(dir.join("data-2/x")), None);
        assert_eq!(inside(dir.clone()), None);
        assert_eq!(relative_inside(&dir.join("missing"), &data), None);
    }
}
