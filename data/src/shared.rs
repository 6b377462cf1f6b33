//! The shared reference folder: `../shared` beside the repository, or `$SLR_SHARED`.

use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// The repository root: under cargo (tests, benches, `cargo run`) the nearest folder holding
/// `Cargo.lock` above the running package (`CARGO_MANIFEST_DIR` at run time, so that a build
/// reused from another checkout, as a shared target folder does, still reads this checkout's
/// files); otherwise the workspace folder this crate was compiled in. Tests and benches find
/// `configs/` and `examples/` from it.
pub fn repo_root() -> PathBuf {
    let running = std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
    if let Some(root) = running
        .as_deref()
        .and_then(|dir| dir.ancestors().find(|a| a.join("Cargo.lock").is_file()))
    {
        return root.to_path_buf();
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// The shared folder: `$SLR_SHARED` when set, otherwise `../shared` relative to the repository
/// root. Fails when the folder does not exist.
pub fn shared_dir() -> Result<PathBuf> {
    let dir = match std::env::var_os("SLR_SHARED") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => repo_root().join("..").join("shared"),
    };
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(Error::SharedMissing { path: dir })
    }
}

/// A file or folder inside the shared folder, which must exist.
pub fn shared_path(relative: impl AsRef<Path>) -> Result<PathBuf> {
    let p = shared_dir()?.join(relative);
    if p.exists() {
        Ok(p)
    } else {
        Err(Error::SharedFileMissing { path: p })
    }
}
