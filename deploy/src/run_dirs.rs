//! The run directories a command over existing runs works on (`rewsac tensorboard`,
//! `rewsac compact`): found under the directories a user names, and held while rewritten.

use std::path::{Path, PathBuf};

use rewsac_common::train::{RunDir, RunLock};

/// Every run directory under `dirs`, each either a run or a directory holding runs at any
/// depth (an experiment's `--out`), sorted and without repeats.
///
/// # Errors
/// If a directory holds no run or cannot be read.
pub fn find_all(dirs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut runs = Vec::new();
    for dir in dirs {
        let before = runs.len();
        find_runs(dir, &mut runs)?;
        if runs.len() == before {
            anyhow::bail!(
                "{} holds no run directory (a directory with config.toml and metrics/)",
                dir.display()
            );
        }
    }
    runs.sort();
    runs.dedup();
    Ok(runs)
}

/// Appends `dir` if it is a run directory, else every run directory below it.
fn find_runs(dir: &Path, runs: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let run = RunDir::at(dir);
    if run.config_path().is_file() && run.metrics_dir().is_dir() {
        runs.push(dir.to_path_buf());
        return Ok(());
    }
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
    for entry in entries {
        let entry = entry.map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            find_runs(&entry.path(), runs)?;
        }
    }
    Ok(())
}

/// What [`hold`] found.
pub enum Held {
    /// Nobody else is using the run; the lock, if the run has a lock file, is held until this
    /// is dropped (a run that was never run here has none, and none is made in it).
    Free(Option<RunLock>),
    /// Another process is training it; the error names the process.
    Busy(anyhow::Error),
}

/// Takes `run`'s lock for a rewrite of its files.
///
/// # Errors
/// If the lock file exists but cannot be opened or locked for another reason than a holder.
pub fn hold(run: &RunDir) -> anyhow::Result<Held> {
    if !run.lock_path().exists() {
        return Ok(Held::Free(None));
    }
    match run.lock() {
        Ok(lock) => Ok(Held::Free(Some(lock))),
        Err(e) if run.is_locked() => Ok(Held::Busy(e)),
        Err(e) => Err(e),
    }
}
