//! `rewsac-learner`: the process that runs SAC updates on reweighted imaginary and real data and publishes policy/critic snapshots.
//!
//! Not implemented yet: the distributed pipeline is issue 7. Until then this binary parses its
//! arguments and exits with status 2 and a message saying so.

use clap::Parser;

/// rewsac-learner — NOT IMPLEMENTED YET (the multi-process pipeline is issue 7).
///
/// The process that runs SAC updates on reweighted imaginary and real data and publishes policy/critic snapshots.
/// Today it only parses its arguments and exits with status 2; use `rewsac rollout`
/// (and, once they land, `rewsac train` / `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-learner", version, verbatim_doc_comment)]
struct Cli {
    #[command(flatten)]
    args: rewsac_common::process::ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let _cli = Cli::parse();
    rewsac_common::process::not_implemented_yet("rewsac-learner")
}
