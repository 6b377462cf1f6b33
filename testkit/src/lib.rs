//! What slr's tests, benchmarks and examples share (a dev-dependency only; never part of a
//! library's API): the shared reference folder (`../shared` beside the repository, or
//! `$SLR_SHARED`), where a missing fixture fails the test unless skips were asked for.

use std::path::{Path, PathBuf};

/// Whether tests may skip what they cannot run (a missing fixture, no browser, no Vulkan
/// driver): only when `SLR_ALLOW_SKIP` is set to something other than `0` or the empty string.
/// By default a test that cannot check anything fails instead of counting as passed.
pub fn skips_allowed() -> bool {
    std::env::var_os("SLR_ALLOW_SKIP").is_some_and(|v| !v.is_empty() && v != "0")
}

/// The path of `relative` inside the shared folder ([`data::shared_path`]). When it is
/// missing, `None` (with a note on stderr, so the caller can skip) if [`skips_allowed`].
///
/// # Panics
/// When it is missing and skips are not allowed: a test that checked nothing is a failure,
/// not a pass.
pub fn shared_for_test(relative: impl AsRef<Path>) -> Option<PathBuf> {
    match data::shared_path(relative) {
        Ok(p) => Some(p),
        Err(e) if skips_allowed() => {
            eprintln!("skipping (SLR_ALLOW_SKIP): {e}");
            None
        }
        Err(e) => panic!(
            "{e}: the tests need the shared folder (../shared or $SLR_SHARED); \
             set SLR_ALLOW_SKIP=1 to skip the tests that need it"
        ),
    }
}
