//! `rewsac`: the command line of rewsac.
//!
//! `rewsac tasks` (every task with its dimensions), `rewsac rollout` (seeded random-policy
//! episodes with their return and speed), `rewsac train` (the single-process trainer),
//! `rewsac launch` (the multi-process pipeline), `rewsac eval` (a run's policy) and
//! `rewsac experiment` (a grid of runs from an experiment file), `rewsac report` (its table
//! and figures), `rewsac bench` (end-to-end throughput) and `rewsac cost` (a run's wall time
//! at the paper's scale, predicted from measured fits and iterations), `rewsac tensorboard`
//! (runs' TensorBoard event files, rewritten from their metrics) and `rewsac compact` (finished
//! runs' per-env-step streams thinned for keeping in git).

mod bench;
mod compact;
mod config_args;
mod cost;
mod eval;
mod exe;
mod experiment;
mod launch;
mod preflight;
mod report;
mod rollout;
mod run_dirs;
mod tail;
mod tensorboard;
mod train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "rewsac", version, about = "ReW-PE-SAC and its baselines on MuJoCo")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every task with its observation and action sizes, frame skip and horizon.
    Tasks,
    /// Run seeded random-policy episodes on a task and print their return and env steps/s.
    Rollout(rollout::Args),
    /// Train in this process and write a run directory (config, metrics, checkpoints, summary).
    Train(train::Args),
    /// Evaluate a run's policy with deterministic episodes.
    Eval(eval::Args),
    /// Train with the multi-process pipeline (actors, model-trainer, weight-meta, learner).
    Launch(launch::Args),
    /// Run every run of an experiment file's grid; skips finished runs, resumes interrupted ones.
    Experiment(experiment::Args),
    /// The paper's table (final return, mean ± std over seeds) and figures of an experiment.
    Report(report::Args),
    /// End-to-end throughput of each algorithm, in one process and in the pipeline.
    Bench(bench::Args),
    /// Predict a long run's wall time from fits and iterations timed at growing replay sizes.
    Cost(cost::Args),
    /// (Re)write the TensorBoard event files of runs from their metrics streams.
    Tensorboard(tensorboard::Args),
    /// Thin finished runs' per-env-step weight streams to every N-th step, for keeping in git.
    Compact(compact::Args),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Tasks => print_tasks().map(|()| std::process::ExitCode::SUCCESS),
        Command::Rollout(args) => rollout::run(&args).map(|()| std::process::ExitCode::SUCCESS),
        Command::Train(args) => train::run(&args),
        Command::Eval(args) => eval::run(&args).map(|()| std::process::ExitCode::SUCCESS),
        Command::Launch(args) => launch::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Report(args) => report::run(&args).map(|()| std::process::ExitCode::SUCCESS),
        Command::Bench(args) => bench::run(&args),
        Command::Cost(args) => cost::run(&args),
        Command::Compact(args) => compact::run(&args).map(|()| std::process::ExitCode::SUCCESS),
        Command::Tensorboard(args) => {
            tensorboard::run(&args).map(|()| std::process::ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("rewsac: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn print_tasks() -> anyhow::Result<()> {
    println!(
        "{:<20} {:<9} {:>7} {:>7} {:>10} {:>7} {:>8}  reward on observations",
        "task", "family", "obs", "act", "frame_skip", "dt", "horizon"
    );
    for info in rewsac_common::env::task_infos()? {
        let s = &info.spec;
        println!(
            "{:<20} {:<9} {:>7} {:>7} {:>10} {:>7.4} {:>8}  {}",
            info.name,
            info.family,
            s.obs_dim,
            s.act_dim,
            s.frame_skip,
            s.dt,
            s.horizon,
            if s.model_functions_exact { "exact" } else { "approximate" }
        );
    }
    Ok(())
}
