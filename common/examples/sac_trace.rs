//! Writes the lockstep trace of a SAC run (`rewsac_common::train::trace`), for
//! `deploy/peers/sb3_sac_lockstep.py` to replay in Stable-Baselines3:
//!
//! ```text
//! cargo run --release -p rewsac-common --example sac_trace -- --task Hopper-v5 --steps 6000 \
//!     --set sac.random_steps=1000 --set sac.threads=1 --out /tmp/trace
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rewsac_common::config::{Algo, Overrides, Preset, resolve};
use rewsac_common::train::trace::trace_sac;

/// A SAC run with every draw written down.
#[derive(Parser)]
struct Args {
    /// Task name.
    #[arg(long, default_value = "Hopper-v5")]
    task: String,
    /// Env steps.
    #[arg(long, default_value_t = 6000)]
    steps: u64,
    /// Seed of every stream.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Defaults: paper, fast or smoke.
    #[arg(long, default_value = "fast")]
    preset: Preset,
    /// Override a config key, as `rewsac train --set`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Write the parameters after every this many updates.
    #[arg(long, default_value_t = 100)]
    record_every: u64,
    /// Run the learner in f32 (as `rewsac train`) instead of f64.
    #[arg(long)]
    f32: bool,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let overrides = Overrides {
        sets: args.sets,
        algo: Some(Algo::Sac),
        task: Some(args.task),
        seed: Some(args.seed),
        steps: Some(args.steps),
        ..Overrides::default()
    };
    let result = resolve(args.preset, &overrides).map_err(anyhow::Error::from).and_then(|config| {
        let updates = if args.f32 {
            trace_sac::<f32>(&config, args.record_every, &args.out)?.updates
        } else {
            trace_sac::<f64>(&config, args.record_every, &args.out)?.updates
        };
        Ok(updates)
    });
    match result {
        Ok(updates) => {
            println!("{updates} updates traced into {}", args.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
