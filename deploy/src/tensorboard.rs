//! `rewsac tensorboard RUN_OR_EXPERIMENT_DIR...`: (re)writes the TensorBoard event files of
//! existing runs from their JSONL metrics streams (`RUN_DIR/tensorboard/`), so that runs made
//! before event files existed, and committed results, can be viewed with
//! `tensorboard --logdir DIR`. A run being trained is left alone: its processes write its
//! event files themselves.

use std::path::{Path, PathBuf};

use rewsac_common::train::RunDir;
use rewsac_common::train::tensorboard::rewrite_run;

/// Arguments of `rewsac tensorboard`.
#[derive(clap::Args)]
pub struct Args {
    /// Run directories, or directories holding runs at any depth (an experiment's `--out`).
    #[arg(required = true, value_name = "RUN_OR_EXPERIMENT_DIR")]
    dirs: Vec<PathBuf>,
}

/// Rewrites the event files of every run under the given directories.
///
/// # Errors
/// If a directory holds no run, cannot be read, or a run's files cannot be read or written.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut runs = Vec::new();
    for dir in &args.dirs {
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
    let mut busy = 0;
    for root in &runs {
        let run = RunDir::at(root);
        // A run that was never run here has no lock file: make none in it.
        let _lock = if run.lock_path().exists() {
            match run.lock() {
                Ok(lock) => Some(lock),
                Err(e) if run.is_locked() => {
                    eprintln!("rewsac tensorboard: skipping {}: {e:#}", root.display());
                    busy += 1;
                    continue;
                }
                Err(e) => return Err(e),
            }
        } else {
            None
        };
        let written = rewrite_run(&run)?;
        let streams: Vec<String> = (written.files.iter())
            .flat_map(|(_, counts)| counts.iter().map(|(s, n)| format!("{s} {n}")))
            .collect();
        eprintln!(
            "rewsac tensorboard: {}: {} event file(s), rows: {}{}",
            run.tensorboard_dir().display(),
            written.files.len(),
            if streams.is_empty() { "none".to_string() } else { streams.join(", ") },
            match written.removed {
                0 => String::new(),
                n => format!(" (replacing {n} old file(s))"),
            }
        );
    }
    eprintln!(
        "rewsac tensorboard: {} run(s) written{}; view them with: tensorboard --logdir {}",
        runs.len() - busy,
        if busy > 0 { format!(", {busy} in use skipped") } else { String::new() },
        args.dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(",")
    );
    Ok(())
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
