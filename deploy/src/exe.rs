//! The running `rewsac` executable, for the commands that start more of it.

use std::path::PathBuf;

/// A path that starts this very executable: `/proc/self/exe` where there is one, which opens
/// the running file even after `cargo build` has replaced it, so a grid or benchmark keeps
/// one build throughout and survives a rebuild beside it ([`std::env::current_exe`] would
/// then name a deleted file).
///
/// # Errors
/// If neither `/proc/self/exe` nor [`std::env::current_exe`] gives one.
pub fn this_executable() -> anyhow::Result<PathBuf> {
    let proc = PathBuf::from("/proc/self/exe");
    if proc.exists() {
        return Ok(proc);
    }
    std::env::current_exe().map_err(|e| anyhow::anyhow!("cannot find the rewsac executable: {e}"))
}
