//! What every pipeline process binary shares: its command-line arguments and, until the
//! pipeline lands (issue 7), the refusal to pretend it runs.

use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments every pipeline process takes from the supervisor.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// Run directory (written by the supervisor).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Resolved run configuration (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Says on stderr that `binary` does not run anything yet and returns exit status 2.
pub fn not_implemented_yet(binary: &str) -> ExitCode {
    eprintln!(
        "{binary}: not implemented yet (the multi-process pipeline is issue 7); nothing was run"
    );
    ExitCode::from(2)
}
