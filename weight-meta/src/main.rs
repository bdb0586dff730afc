//! `rewsac-weight-meta`: the process that runs the meta-gradient updates of the weight network.
//!
//! Not implemented yet: the distributed pipeline is issue 7. Until then this binary parses its
//! arguments and exits with status 2 and a message saying so.

use clap::Parser;

/// rewsac-weight-meta — NOT IMPLEMENTED YET (the multi-process pipeline is issue 7).
///
/// The process that runs the meta-gradient updates of the weight network.
/// Today it only parses its arguments and exits with status 2; use `rewsac rollout`
/// (and, once they land, `rewsac train` / `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-weight-meta", version, verbatim_doc_comment)]
struct Cli {
    #[command(flatten)]
    args: rewsac_common::process::ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let _cli = Cli::parse();
    rewsac_common::process::not_implemented_yet("rewsac-weight-meta")
}
