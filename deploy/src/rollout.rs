//! `rewsac rollout`: seeded random-policy episodes, the smoke test of a task and its speed.

use std::time::Instant;

use anyhow::Context;
use rand::RngExt;
use rewsac_common::env::make_task;
use rewsac_common::rng::{Role, stream};

/// Arguments of `rewsac rollout`.
#[derive(clap::Args)]
pub struct Args {
    /// Task name (see `rewsac tasks`).
    #[arg(long, default_value = "HalfCheetah")]
    task: String,
    /// Seed of the reset noise and of the random actions.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of episodes.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    episodes: u64,
}

/// Runs the episodes with actions uniform in the action bounds and prints one line each.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut task = make_task(&args.task)?;
    let spec = task.spec().clone();
    let mut reset_rng = stream(args.seed, Role::Reset, 0);
    let mut action_rng = stream(args.seed, Role::Actor, 0);
    let mut action = vec![0.0; spec.act_dim];
    let (mut total_steps, mut total_secs) = (0u64, 0.0);
    for episode in 0..args.episodes {
        task.reset(&mut reset_rng);
        let (mut ret, mut steps) = (0.0, 0u64);
        let start = Instant::now();
        loop {
            for (i, a) in action.iter_mut().enumerate() {
                *a = action_rng.random_range(spec.action_low[i]..=spec.action_high[i]);
            }
            let step = task.step(&action).with_context(|| format!("stepping {}", spec.name))?;
            ret += step.reward;
            steps += 1;
            if step.terminated || step.truncated {
                break;
            }
        }
        let secs = start.elapsed().as_secs_f64();
        total_steps += steps;
        total_secs += secs;
        println!(
            "task {} seed {} episode {}: return {:.3}, length {}, {:.0} env steps/s",
            spec.name,
            args.seed,
            episode,
            ret,
            steps,
            steps as f64 / secs
        );
    }
    if args.episodes > 1 {
        println!(
            "total: {total_steps} env steps, {:.0} env steps/s",
            total_steps as f64 / total_secs
        );
    }
    Ok(())
}
