//! Writing files so that nothing is ever half written: every output goes to a temporary file in
//! its own folder, is flushed to the disk (`fsync`), and is renamed over its final name; the
//! folder is synced after the rename. A failure (a full disk, an error while encoding) removes
//! the temporary file; a temporary file left by a killed process is removed by the next write
//! of the same name.
//!
//! Temporary names are `.{name}.tmp{pid}` (files) and `.tmp-{tag}-{pid}` (folders, see
//! [`temp_dir`]): the process id tells a leftover of a dead process from the work of a live one.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// The folder of `path` (`.` for a bare file name).
fn parent(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Whether process `pid` is alive on this machine (a process we cannot signal counts as alive).
pub fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    #[cfg(unix)]
    {
        // SAFETY: signal 0 only checks that the process exists; nothing is sent.
        let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
    }
    #[cfg(not(unix))]
    {
        true
    }
}

/// The process id a temporary name ends with after `prefix`, if any.
fn temp_pid(name: &str, prefix: &str) -> Option<u32> {
    let rest = name.strip_prefix(prefix)?;
    // `.tmp-{tag}-{pid}` and `.{name}.tmp{pid}`: the pid is the last run of digits.
    let digits = rest.rsplit(['-', 'p']).next()?;
    (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// Removes the entries of `dir` whose names start with `prefix` and end in the id of a process
/// that no longer runs (files or folders left by an interrupted write); returns how many.
pub fn remove_stale(dir: &Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(pid) = temp_pid(name, prefix) else {
            continue;
        };
        if process_alive(pid) {
            continue;
        }
        let path = entry.path();
        let gone = match entry.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(&path).is_ok(),
            _ => std::fs::remove_file(&path).is_ok(),
        };
        if gone {
            tracing::info!(path = %path.display(), "removed a leftover of an interrupted write");
            removed += 1;
        }
    }
    removed
}

/// Flushes a folder's entries (a rename inside it) to the disk. Best effort: some file systems
/// cannot sync folders.
pub fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

/// Flushes every file of folder `dir` (not recursive), then the folder itself.
pub fn sync_tree(dir: &Path) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            std::fs::File::open(entry.path())?.sync_all()?;
        }
    }
    sync_dir(dir);
    Ok(())
}

/// Writes a file atomically, its content produced by `fill` into a buffered writer. Any leftover
/// temporary file of this name from a dead process is removed first; on any error the temporary
/// file is removed and the final name is untouched.
///
/// A link planted at `path` is replaced, never followed: the rename replaces the directory
/// entry itself.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = parent(path);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Error::invalid(path.display().to_string(), "not a file name"))?;
    let prefix = format!(".{name}.tmp");
    remove_stale(dir, &prefix);
    let tmp = dir.join(format!("{prefix}{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        // `create_new` after removing our own stale copy: never write through a link planted
        // under the temporary name.
        let _ = std::fs::remove_file(&tmp);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    sync_dir(dir);
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_atomic_with`]): a reader never sees a
/// half-written file, and a full disk leaves the old file (or none) and no temporary.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// A fresh temporary folder `.tmp-{tag}-{pid}` inside `dir`, for outputs that are folders
/// (written in full, then renamed into place); leftovers of dead processes are removed first.
pub fn temp_dir(dir: &Path, tag: &str) -> Result<PathBuf> {
    remove_stale(dir, ".tmp-");
    let tmp = dir.join(format!(".tmp-{tag}-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    Ok(tmp)
}

/// Puts folder `new` in the place of folder `target` so that at every instant `target` names a
/// complete folder (the old one, then the new one): on Linux by one atomic exchange of the two
/// names (`renameat2(RENAME_EXCHANGE)`), after which the old content, now under `new`'s name, is
/// removed. Where the exchange is not available, the old folder is first renamed aside to
/// `{new}.old` (which [`repair_swap`] puts back if the process dies in between).
pub fn replace_dir(new: &Path, target: &Path) -> Result<()> {
    if !target.exists() {
        std::fs::rename(new, target).map_err(|e| Error::io(target, e))?;
        sync_dir(parent(target));
        return Ok(());
    }
    if exchange(new, target).is_ok() {
        sync_dir(parent(target));
        let _ = std::fs::remove_dir_all(new);
        return Ok(());
    }
    let old = aside(new);
    let _ = std::fs::remove_dir_all(&old);
    std::fs::rename(target, &old).map_err(|e| Error::io(target, e))?;
    std::fs::rename(new, target).map_err(|e| Error::io(target, e))?;
    sync_dir(parent(target));
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Where [`replace_dir`]'s fallback keeps the old folder while it swaps.
fn aside(new: &Path) -> PathBuf {
    let mut name = new.as_os_str().to_owned();
    name.push(".old");
    PathBuf::from(name)
}

/// After an interruption of [`replace_dir`]'s fallback: when `target` is missing but the old
/// folder was set aside as `{new}.old`, puts it back. Returns whether it did.
pub fn repair_swap(new: &Path, target: &Path) -> bool {
    let old = aside(new);
    if !target.exists() && old.is_dir() && std::fs::rename(&old, target).is_ok() {
        sync_dir(parent(target));
        return true;
    }
    false
}

/// Exchanges the names of two existing paths atomically.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: two NUL-terminated paths relative to the working directory; the call only renames.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_carry_the_pid() {
        assert_eq!(temp_pid(".a.png.tmp123", ".a.png.tmp"), Some(123));
        assert_eq!(temp_pid(".tmp-best-77", ".tmp-"), Some(77));
        assert_eq!(temp_pid(".tmp-12-4567", ".tmp-"), Some(4567));
        assert_eq!(temp_pid(".a.png.tmpx", ".a.png.tmp"), None);
        assert_eq!(temp_pid("a.png", ".a.png.tmp"), None);
    }

    #[test]
    fn a_failed_write_leaves_neither_a_file_nor_a_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let err = write_atomic_with(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn leftovers_of_dead_processes_are_removed_by_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        // A pid far above any pid_max: no such process.
        let dead = dir.path().join(".out.bin.tmp999999999");
        std::fs::write(&dead, b"stale").unwrap();
        let live = dir.path().join(format!(".other.tmp{}", std::process::id()));
        std::fs::write(&live, b"mine").unwrap();
        write_atomic(&dir.path().join("out.bin"), b"new").unwrap();
        assert!(!dead.exists());
        assert!(live.exists());
        assert_eq!(std::fs::read(dir.path().join("out.bin")).unwrap(), b"new");
    }

    #[test]
    fn a_link_at_the_target_is_replaced_not_followed() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"keep").unwrap();
        let link = dir.path().join("mask.png");
        #[cfg(unix)]
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        write_atomic(&link, b"png").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        assert_eq!(std::fs::read(&link).unwrap(), b"png");
    }

    #[test]
    fn replacing_a_folder_keeps_a_complete_one_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("best");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("state.json"), b"old").unwrap();
        let new = temp_dir(dir.path(), "best").unwrap();
        std::fs::write(new.join("state.json"), b"new").unwrap();
        replace_dir(&new, &target).unwrap();
        assert_eq!(std::fs::read(target.join("state.json")).unwrap(), b"new");
        assert!(!new.exists());
        // The fallback's interrupted state: the old folder set aside, no target.
        let new = dir.path().join(".tmp-best-1");
        std::fs::rename(&target, aside(&new)).unwrap();
        assert!(repair_swap(&new, &target));
        assert_eq!(std::fs::read(target.join("state.json")).unwrap(), b"new");
    }
}
