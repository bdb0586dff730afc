//! `rewsac bench`: end-to-end throughput of each algorithm on one task, single-process
//! (`rewsac train`) and pipeline (`rewsac launch`, `sync` and `async`), for a fixed number of
//! learning iterations after the random steps. Each run is a child process in a directory of
//! its own; its rates are the learner's `train.jsonl` windows after the random steps (env
//! steps/s, updates/s) and the meta steps in those windows (`weights.jsonl`). The table is
//! printed and written to `bench.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use anyhow::Context;
use rewsac_common::config::Algo;

use crate::config_args::{ConfigArgs, numbered};
use crate::report::jsonl;

/// Arguments of `rewsac bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The algorithms, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "sac,pe-sac,rew-pe-sac")]
    algos: Vec<Algo>,
    /// How each is run, comma-separated: `train` (one process), `sync`, `async` (the pipeline).
    #[arg(long, value_delimiter = ',', default_value = "train,sync,async")]
    runners: Vec<String>,
    /// Learning iterations after the random steps.
    #[arg(long, default_value_t = 500)]
    iterations: u64,
    /// Rows of train.jsonl over the learning iterations: the windows the rates come from.
    #[arg(long, default_value_t = 5)]
    windows: u64,
    /// Actors (default: one per core), in the single process as in the pipeline.
    #[arg(long)]
    actors: Option<usize>,
    /// `async` mode's max staleness.
    #[arg(long, default_value_t = 2)]
    max_staleness: u64,
    /// Where the runs and bench.md go (default: runs/bench/<task>, numbered if taken).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    config: ConfigArgs,
}

/// One row of the table.
struct Row {
    algo: Algo,
    runner: String,
    env_steps_per_s: Vec<f64>,
    updates_per_s: Vec<f64>,
    meta_steps_per_s: Vec<f64>,
    wall_s: f64,
}

/// Runs the benchmark.
///
/// # Errors
/// A bad config, runner or iteration count (before anything runs), or a run that fails.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if let Some(r) = args.runners.iter().find(|r| !["train", "sync", "async"].contains(&r.as_str()))
    {
        anyhow::bail!("--runners: unknown runner `{r}`; runners: train, sync, async");
    }
    if args.iterations == 0 || args.windows == 0 || args.windows > args.iterations {
        anyhow::bail!(
            "--iterations and --windows must be positive, with at most one window an iteration"
        );
    }
    if args.config.run_dir.is_some() || args.config.algo.is_some() || args.config.steps.is_some() {
        anyhow::bail!(
            "rewsac bench sets --algo, --steps and --run-dir itself: give --algos, --iterations and --out"
        );
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let actors = args.actors.unwrap_or(cores);
    let (base, _) = args.config.resolve(&[format!("pipeline.actors={actors}")])?;
    let per_iteration = base.pipeline.steps_per_actor * actors as u64;
    let random = base.sac.random_steps.div_ceil(per_iteration) * per_iteration;
    let learning = args.iterations * per_iteration;
    let window = learning / args.windows;
    let out =
        args.out.clone().unwrap_or_else(|| numbered(&format!("runs/bench/{}", base.run.task)));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let exe = crate::exe::this_executable()?;
    let mut rows = Vec::new();
    for &algo in &args.algos {
        for runner in &args.runners {
            let dir = out.join(format!("{}-{runner}", algo.name()));
            let mut c = Command::new(&exe);
            c.arg(if runner == "train" { "train" } else { "launch" });
            c.args(args.config.forwarded());
            c.args(["--algo", algo.name(), "--steps", &(random + learning).to_string()]);
            for set in [
                format!("log.train_every={window}"),
                format!("eval.every={}", 10 * (random + learning)),
                format!("checkpoint.every={}", 10 * (random + learning)),
            ] {
                c.args(["--set", &set]);
            }
            match runner.as_str() {
                "train" => c.args(["--set", &format!("pipeline.actors={actors}")]),
                "sync" => c.args(["--actors", &actors.to_string(), "--mode", "sync"]),
                _ => c
                    .args(["--actors", &actors.to_string(), "--mode", "async", "--max-staleness"])
                    .arg(args.max_staleness.to_string()),
            };
            c.arg("--run-dir").arg(&dir);
            eprintln!(
                "rewsac bench: {} with {runner} ({} env steps) -> {}",
                algo.name(),
                random + learning,
                dir.display()
            );
            let log = std::fs::File::create(out.join(format!("{}-{runner}.log", algo.name())))?;
            let status = c.stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log).status()?;
            if !status.success() {
                anyhow::bail!(
                    "{} with {runner} failed ({status}); see {}",
                    algo.name(),
                    out.join(format!("{}-{runner}.log", algo.name())).display()
                );
            }
            rows.push(measure(algo, runner, &dir, random)?);
        }
    }
    let table = table(&rows, &base.run.task, actors, args.iterations);
    std::fs::write(out.join("bench.md"), &table)?;
    print!("{table}");
    Ok(ExitCode::SUCCESS)
}

/// The rates of the windows that start after the random steps.
fn measure(algo: Algo, runner: &str, dir: &Path, random: u64) -> anyhow::Result<Row> {
    let train = jsonl(&dir.join("metrics/train.jsonl"));
    let meta: Vec<u64> = jsonl(&dir.join("metrics/weights.jsonl"))
        .iter()
        .filter(|r| !r["meta"].is_null())
        .filter_map(|r| r["env_step"].as_u64())
        .collect();
    let mut row = Row {
        algo,
        runner: runner.to_string(),
        env_steps_per_s: Vec::new(),
        updates_per_s: Vec::new(),
        meta_steps_per_s: Vec::new(),
        wall_s: train.last().and_then(|r| r["wall_s"].as_f64()).unwrap_or(f64::NAN),
    };
    for pair in train.windows(2) {
        let step = |r: &serde_json::Value| r["env_step"].as_u64().unwrap_or(0);
        let wall = |r: &serde_json::Value| r["wall_s"].as_f64().unwrap_or(f64::NAN);
        let (from, to) = (step(&pair[0]), step(&pair[1]));
        if from < random {
            continue;
        }
        let secs = wall(&pair[1]) - wall(&pair[0]);
        row.env_steps_per_s.push(pair[1]["env_steps_per_s"].as_f64().unwrap_or(f64::NAN));
        row.updates_per_s.push(pair[1]["updates_per_s"].as_f64().unwrap_or(f64::NAN));
        let metas = meta.iter().filter(|&&s| s > from && s <= to).count();
        row.meta_steps_per_s.push(metas as f64 / secs);
    }
    if row.env_steps_per_s.is_empty() {
        anyhow::bail!("{}: no train.jsonl window after the random steps", dir.display());
    }
    Ok(row)
}

fn min_median(values: &[f64]) -> String {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    format!("{:.2} / {:.2}", v[0], v[v.len() / 2])
}

fn table(rows: &[Row], task: &str, actors: usize, iterations: u64) -> String {
    let mut t = format!(
        "{task}, {iterations} learning iterations after the random steps, {actors} actors; min / median over the train.jsonl windows\n\n\
         | algorithm | runner | env steps/s | updates/s | meta steps/s | wall s |\n|---|---|---|---|---|---|\n"
    );
    for r in rows {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {:.1} |",
            r.algo.name(),
            r.runner,
            min_median(&r.env_steps_per_s),
            min_median(&r.updates_per_s),
            min_median(&r.meta_steps_per_s),
            r.wall_s
        );
    }
    t
}
