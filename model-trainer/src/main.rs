//! `rewsac-model-trainer`: the process that trains the bootstrapped ensemble and generates imaginary rollouts.
//!
//! Not implemented yet: the distributed pipeline is issue 7. Until then this binary parses its
//! arguments and exits with status 2 and a message saying so.

use clap::Parser;

/// rewsac-model-trainer — NOT IMPLEMENTED YET (the multi-process pipeline is issue 7).
///
/// The process that trains the bootstrapped ensemble and generates imaginary rollouts.
/// Today it only parses its arguments and exits with status 2; use `rewsac rollout`
/// (and, once they land, `rewsac train` / `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-model-trainer", version, verbatim_doc_comment)]
struct Cli {
    #[command(flatten)]
    args: rewsac_common::process::ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let _cli = Cli::parse();
    rewsac_common::process::not_implemented_yet("rewsac-model-trainer")
}
