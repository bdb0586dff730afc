//! `rewsac tensorboard RUN_OR_EXPERIMENT_DIR...`: (re)writes the TensorBoard event files of
//! existing runs from their JSONL metrics streams (`RUN_DIR/tensorboard/`), so that runs made
//! before event files existed, and committed results, can be viewed with
//! `tensorboard --logdir DIR`. A run being trained is left alone: its processes write its
//! event files themselves.

use std::path::PathBuf;

use rewsac_common::train::RunDir;
use rewsac_common::train::tensorboard::rewrite_run;

use crate::run_dirs::{self, Held};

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
    let runs = run_dirs::find_all(&args.dirs)?;
    let mut busy = 0;
    for root in &runs {
        let run = RunDir::at(root);
        let _lock = match run_dirs::hold(&run)? {
            Held::Free(lock) => lock,
            Held::Busy(e) => {
                eprintln!("rewsac tensorboard: skipping {}: {e:#}", root.display());
                busy += 1;
                continue;
            }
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
