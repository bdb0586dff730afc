//! What every process binary of rewsac shares: one tracing set-up, the arguments the
//! supervisor passes, and the stop flag raised by SIGINT or SIGTERM.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Arguments every pipeline process takes from the supervisor.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// The run directory; its `config.toml` is the run's resolved configuration.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// The run id: the services of the run are named `rewsac/<run-id>/…`.
    #[arg(long)]
    pub run_id: String,
    /// Continue from this process's checkpoint part of this iteration.
    #[arg(long)]
    pub resume_at: Option<u64>,
}

/// Logs through `tracing` to `file` (appending), or to stderr; `RUST_LOG` chooses the
/// level (default `default_level`).
///
/// # Errors
/// If the log file cannot be opened.
pub fn init_logging(file: Option<&Path>, default_level: &str) -> std::io::Result<()> {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    match file {
        Some(path) => {
            let f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
            builder.with_ansi(false).with_writer(std::sync::Mutex::new(f)).init();
        }
        None => builder.with_writer(std::io::stderr).init(),
    }
    Ok(())
}

/// A flag raised by SIGINT or SIGTERM (after which the process should finish cleanly).
///
/// # Errors
/// If a handler is already installed.
pub fn stop_on_signals() -> Result<Arc<AtomicBool>, ctrlc::Error> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    Ok(stop)
}

/// The exit status of process `name` after `result`, which is also logged: 0 when it
/// finished, 130 when it was told to stop first, 1 (the error on stderr) when it failed. When
/// the supervisor that started it is gone, the shared memory of run `run_id` is removed first.
pub fn exit_code(name: &str, run_id: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    if crate::pipeline::cleanup::supervisor_gone() {
        // Nobody else will: the last process out leaves no shared memory of the run.
        let removed = crate::pipeline::cleanup::remove(run_id);
        tracing::info!("{name}: the supervisor is gone; removed {removed} shared-memory files");
    }
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e)
            if e.chain().any(|c| {
                matches!(c.downcast_ref(), Some(crate::ipc::IpcError::Stopped { .. }))
            }) =>
        {
            tracing::info!("{name}: stopped before the run's end");
            std::process::ExitCode::from(130)
        }
        Err(e) => {
            tracing::error!("{name}: {e:#}");
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
