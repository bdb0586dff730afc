//! `rewsac train`: resolve the config, train in this process, write the run directory.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::config_args::ConfigArgs;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rewsac_common::config::{Config, load_resolved};
use rewsac_common::train::{Outcome, Progress, RunDir, Summary, TrainOptions, train};

/// Arguments of `rewsac train`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Continue the run in this directory from its latest checkpoint (its config.toml is used;
    /// only --steps and --threads may change).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["algo", "task", "seed", "preset", "config", "sets", "run_dir"])]
    resume: Option<PathBuf>,
    /// Threads of this process, 1 or 2 (sets sac.threads and model.threads). Every result is
    /// the same for either, so a resumed run may take both cores once another has finished;
    /// its config.toml keeps the count it started with.
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
}

/// Runs `rewsac train`; exit status 0 when the run completed, 130 when Ctrl-C stopped it
/// (after writing a checkpoint).
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let (config, run_dir, resume) = match &args.resume {
        Some(dir) => {
            let mut config = load_resolved(&RunDir::at(dir).config_path())
                .with_context(|| format!("{} is not a run directory to resume", dir.display()))?;
            if let Some(steps) = args.config.steps {
                config.run.steps = steps;
                config.validate()?;
            }
            (config, dir.clone(), true)
        }
        None => {
            let (config, dir) = args.config.resolve(&[])?;
            (config, dir, false)
        }
    };
    let mut config = config;
    if let Some(n) = args.threads {
        config.sac.threads = n;
        config.model.threads = n;
        config.validate().context("--threads")?;
    }
    let what = format!("rewsac train {}", run_dir.display());
    crate::preflight::check_runs(&what, &[crate::preflight::footprints(&config, false)?])?;
    let stop = Arc::new(AtomicBool::new(false));
    let handler_flag = stop.clone();
    ctrlc::set_handler(move || handler_flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;

    eprintln!(
        "rewsac train: {} on {}, seed {}, {} env steps -> {} ({}, {} GEMM kernel)",
        config.run.algo.name(),
        config.run.task,
        config.run.seed,
        config.run.steps,
        run_dir.display(),
        env!("REWSAC_BUILD"),
        rewsac_common::nn::gemm_kernel()
    );
    if (config.sac.threads > 1 || config.model.threads > 1) && !rewsac_common::par::has_helper() {
        eprintln!(
            "rewsac train: one CPU to run on, so sac.threads and model.threads act as 1 (same results)"
        );
    }
    let mut display = ProgressDisplay::new(&config);
    let options = TrainOptions {
        run_dir: &run_dir,
        resume,
        stop: &stop,
        progress: &mut |p| display.update(p),
        build: env!("REWSAC_BUILD"),
    };
    let outcome = train(&config, options);
    display.finish();
    match outcome? {
        Outcome::Completed(s) => {
            print_result(&s, &run_dir);
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Interrupted { env_steps } => {
            eprintln!(
                "rewsac train: interrupted at env step {env_steps}; checkpoint written. Continue with: rewsac train --resume {}",
                run_dir.display()
            );
            Ok(ExitCode::from(130))
        }
    }
}

/// The line a finished run ends with (on stdout).
pub fn print_result(s: &Summary, run_dir: &Path) {
    println!(
        "{} {} seed {}: {} env steps, eval return {:.1} ± {:.1} (best {:.1}), {:.0} s; run in {}",
        s.algo,
        s.task,
        s.seed,
        s.env_steps,
        s.final_eval_return_mean,
        s.final_eval_return_std,
        s.best_eval_return_mean,
        s.wall_s,
        run_dir.display()
    );
}

/// A progress bar on a terminal; a plain line every `log.train_every` steps otherwise.
struct ProgressDisplay {
    bar: Option<ProgressBar>,
    line_every: u64,
    /// The env step and time of the last plain line (or of this process's first step).
    last_line: Option<(u64, std::time::Instant)>,
}

impl ProgressDisplay {
    fn new(config: &Config) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(config.run.steps);
            let style = ProgressStyle::with_template(
                "{bar:30} {pos}/{len} env steps  {per_sec}  ETA {eta}  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar
        });
        Self { bar, line_every: config.log.train_every, last_line: None }
    }

    fn message(p: &Progress) -> String {
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        format!("return {}  eval {}", fmt(p.last_return), fmt(p.last_eval))
    }

    fn update(&mut self, p: &Progress) {
        // A resumed run starts mid-way: its first line counts from its own first step.
        let (from, since) =
            *self.last_line.get_or_insert((p.env_steps - 1, std::time::Instant::now()));
        match &self.bar {
            Some(bar) => {
                bar.set_position(p.env_steps);
                if p.env_steps.is_multiple_of(100) {
                    bar.set_message(Self::message(p));
                }
            }
            None if p.env_steps.is_multiple_of(self.line_every) => {
                // The rate of the last interval, not of the whole run: the random steps run
                // thousands of steps a second and would make every later estimate too fast.
                let secs = since.elapsed().as_secs_f64().max(1e-9);
                let rate = (p.env_steps - from) as f64 / secs;
                let eta = (p.total_steps - p.env_steps) as f64 / rate.max(1e-9);
                self.last_line = Some((p.env_steps, std::time::Instant::now()));
                eprintln!(
                    "step {}/{}  {}  {rate:.0} env steps/s  ETA {eta:.0} s",
                    p.env_steps,
                    p.total_steps,
                    Self::message(p),
                );
            }
            None => {}
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
