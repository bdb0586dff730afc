//! `rewsac experiment FILE`: every run of an experiment file's grid (task × algorithm ×
//! variant × seed, in that order), `--jobs` at a time, each a `rewsac train` (or `rewsac
//! launch`) child with its own run directory under the experiment's directory. Finished runs
//! are skipped and interrupted ones resumed, so the command can be run again after any stop; a
//! kept run whose config the file no longer gives is refused, not reused. One progress bar
//! covers the grid's env steps.
//!
//! On a cluster, `--slurm` submits the grid as one Slurm job array ([`slurm`]) whose tasks each
//! run `--run I` ([`single`]); `--status` says where every run stands ([`status`]).

mod plan;
mod single;
mod slurm;
mod status;

use std::collections::VecDeque;
use std::io::Write;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
pub use plan::run_names;
use plan::{Plan, RunSpec, Runner, State};

/// Arguments of `rewsac experiment`.
#[derive(clap::Args)]
pub struct Args {
    /// The experiment file, e.g. deploy/experiments/quick.toml.
    file: PathBuf,
    /// Runs at a time (default: the file's `experiment.jobs`).
    #[arg(long)]
    jobs: Option<usize>,
    /// The experiment's directory (default: runs/experiments/<file name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Threads of each run it starts or resumes (`sac.threads` and `model.threads`, 1 or 2):
    /// results do not depend on them, so a grid can take both cores for its last run.
    #[arg(long)]
    threads: Option<usize>,
    /// Submit the grid's unfinished runs to Slurm as one job array (see the file's [slurm]).
    #[arg(long, conflicts_with_all = ["run", "status"])]
    slurm: bool,
    /// With --slurm: print the job-array script instead of submitting it.
    #[arg(long, requires = "slurm")]
    dry_run: bool,
    /// Run only the grid's run of this index (0-based, in the file's order), in the
    /// foreground: what each Slurm array task executes.
    #[arg(long, value_name = "I", conflicts_with = "status")]
    run: Option<usize>,
    /// One line per run: pending, queued, running, requeued, finished or failed.
    #[arg(long)]
    status: bool,
    #[command(flatten)]
    slurm_flags: slurm::SlurmFlags,
}

impl Args {
    /// The command that gives these arguments again.
    fn command_line(&self) -> String {
        let mut line = format!("rewsac experiment {}", self.file.display());
        if let Some(out) = &self.out {
            line += &format!(" --out {}", out.display());
        }
        if let Some(jobs) = self.jobs {
            line += &format!(" --jobs {jobs}");
        }
        if let Some(threads) = self.threads {
            line += &format!(" --threads {threads}");
        }
        line
    }
}

/// A run in progress.
struct Running {
    run: usize,
    child: Child,
}

/// sysexits' "temporary failure, try again later".
const EX_TEMPFAIL: u8 = 75;

/// Runs the experiment; exit status 0 when every run is finished, 130 when it or a run was
/// stopped (the runs in progress write their checkpoints), 1 when a run failed (the others in
/// progress end first), 75 when the runs left are held by another process.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let plan = Plan::load(&args.file, args.out.as_deref(), args.threads)?;
    if args.status {
        status::print(&plan)?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(index) = args.run {
        return single::run(&plan, &args.file, index);
    }
    if args.slurm {
        slurm::submit(&plan, &args.file, &args.slurm_flags, args.dry_run)?;
        return Ok(ExitCode::SUCCESS);
    }
    let jobs = args.jobs.unwrap_or(plan.jobs);
    if jobs == 0 {
        anyhow::bail!("--jobs 0: give at least 1");
    }
    let states: Vec<State> = plan.runs.iter().map(RunSpec::state).collect::<Result<_, _>>()?;
    check_memory(&plan, jobs)?;
    if args.threads.is_some()
        && plan.runner == Runner::Launch
        && states.contains(&State::Interrupted)
    {
        anyhow::bail!(
            "--threads: a pipeline run resumes on the threads it started with; leave --threads out"
        );
    }
    let logs = plan.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| {
        format!("cannot create the experiment directory {}", plan.out.display())
    })?;
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("cannot read {}", args.file.display()))?;
    // Its `config` path is relative to the original's folder, which the copy must say.
    let origin = format!(
        "# {} as `rewsac experiment` last ran it here; its paths are relative to that file.\n",
        args.file.display()
    );
    std::fs::write(plan.out.join("experiment.toml"), origin + &text).with_context(|| {
        format!("cannot copy {} into {}", args.file.display(), plan.out.display())
    })?;
    let count = |s: State| states.iter().filter(|&&t| t == s).count();
    let elsewhere = match count(State::Elsewhere) {
        0 => String::new(),
        n => format!(", {n} running in another process"),
    };
    eprintln!(
        "rewsac experiment: {} runs ({} finished, {} to resume, {} to start{elsewhere}), {jobs} at a time -> {}",
        plan.runs.len(),
        count(State::Finished),
        count(State::Interrupted),
        count(State::Fresh),
        plan.out.display()
    );
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;

    let total: u64 = plan.runs.iter().map(|r| r.config.run.steps).sum();
    let bar = progress_bar(total);
    let mut pending: VecDeque<usize> = (0..plan.runs.len())
        .filter(|&i| !matches!(states[i], State::Finished | State::Elsewhere))
        .collect();
    let mut finished: Vec<bool> = states.iter().map(|&s| s == State::Finished).collect();
    // The ETA counts from what is left, not from the runs done before.
    bar.set_position(steps_done(&plan, &finished));
    bar.reset_eta();
    let (mut running, mut failed, mut stopping) = (Vec::<Running>::new(), None, false);
    // Runs stopped by a signal sent to them, not to this process.
    let mut stopped_outside = 0;
    loop {
        if stop.load(Ordering::Relaxed) && !stopping {
            stopping = true;
            say(&bar, "rewsac experiment: stopping; the runs in progress write their checkpoints");
            for r in &running {
                // SAFETY: kill(2) on a child not yet reaped.
                unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGINT) };
            }
        }
        while running.len() < jobs && !stopping && failed.is_none() {
            let Some(i) = pending.pop_front() else { break };
            let spec = &plan.runs[i];
            let state = spec.state()?;
            if state == State::Elsewhere {
                say(&bar, format!("left alone {}: another process started it", spec.name));
                continue;
            }
            let resume = state == State::Interrupted;
            let threads = if resume { args.threads } else { None };
            let child = start(spec, plan.runner, resume, threads, &logs, "")?;
            say(&bar, format!("{} {}", if resume { "resumed" } else { "started" }, spec.name));
            running.push(Running { run: i, child });
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
        let mut still = Vec::new();
        for mut r in running {
            let spec = &plan.runs[r.run];
            match r.child.try_wait()? {
                None => still.push(r),
                Some(status) if status.success() => {
                    finished[r.run] = true;
                    say(&bar, format!("finished {}: {}", spec.name, result_line(&spec.dir)));
                }
                Some(status) if status.code() == Some(130) => {
                    stopped_outside += usize::from(!stopping);
                    say(&bar, format!("interrupted {} (checkpoint written)", spec.name));
                }
                Some(status) => {
                    let log = logs.join(format!("{}.log", spec.name));
                    say(
                        &bar,
                        format!(
                            "failed {} ({status}); the end of {}:\n{}",
                            spec.name,
                            log.display(),
                            crate::tail::last_lines(&log, 15)
                        ),
                    );
                    failed.get_or_insert(r.run);
                }
            }
        }
        running = still;
        bar.set_position(steps_done(&plan, &finished));
    }
    bar.finish_and_clear();
    let left = finished.iter().filter(|f| !**f).count();
    if let Some(i) = failed {
        eprintln!(
            "rewsac experiment: run {} failed; {left} of {} runs not finished. Fix it and run the same command again: finished runs are kept",
            plan.runs[i].name,
            plan.runs.len()
        );
        return Ok(ExitCode::FAILURE);
    }
    if left > 0 && !stopping && stopped_outside == 0 {
        // What this process could do is done; the rest belongs to another one.
        eprintln!(
            "rewsac experiment: {left} of {} runs not finished: another process is running them; run the same command again when it ends",
            plan.runs.len()
        );
        return Ok(ExitCode::from(EX_TEMPFAIL));
    }
    if left > 0 && !stopping {
        eprintln!(
            "rewsac experiment: {left} of {} runs not finished, {stopped_outside} of them stopped by a signal sent to the run (checkpoint written); run the same command again to resume",
            plan.runs.len()
        );
        return Ok(ExitCode::from(130));
    }
    if left > 0 {
        eprintln!(
            "rewsac experiment: stopped with {left} of {} runs not finished; continue with: {}",
            plan.runs.len(),
            args.command_line()
        );
        return Ok(ExitCode::from(130));
    }
    eprintln!("rewsac experiment: all {} runs finished in {}", plan.runs.len(), plan.out.display());
    Ok(ExitCode::SUCCESS)
}

/// Starts `spec` (resumed from its checkpoint, on `threads` if given, or afresh in an empty
/// directory) with its output in `logs/<name>.log`, whose start line ends with `note`. The
/// child has its own process group, so a Ctrl-C reaches it once, through this process, and it
/// is sent SIGINT if this process dies.
fn start(
    spec: &RunSpec,
    runner: Runner,
    resume: bool,
    threads: Option<usize>,
    logs: &Path,
    note: &str,
) -> anyhow::Result<Child> {
    let exe = crate::exe::this_executable()?;
    let command_name = match runner {
        Runner::Train => "train",
        Runner::Launch => "launch",
    };
    let mut command = Command::new(exe);
    command.arg(command_name);
    if resume {
        command.arg("--resume").arg(&spec.dir);
        if let Some(n) = threads {
            command.arg("--threads").arg(n.to_string());
        }
    } else {
        if spec.dir.exists() {
            // A run stopped before its first checkpoint: nothing of it can be used.
            std::fs::remove_dir_all(&spec.dir)
                .with_context(|| format!("cannot clear {}", spec.dir.display()))?;
        }
        command.args(&spec.args);
    }
    let log_path = logs.join(format!("{}.log", spec.name));
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("cannot open {}", log_path.display()))?;
    let how = match (resume, threads) {
        (false, _) => "(new)".to_string(),
        (true, None) => "--resume".to_string(),
        (true, Some(n)) => format!("--resume --threads {n}"),
    };
    writeln!(log, "== rewsac {command_name} {how}{note}")?;
    command.stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log).process_group(0);
    // SAFETY: prctl is async-signal-safe; it only sets this child's parent-death signal.
    unsafe {
        command.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGINT);
            Ok(())
        });
    }
    command.spawn().with_context(|| format!("cannot start run {}", spec.name))
}

/// Checks that the `jobs` largest runs of the grid fit in this machine's memory side by side,
/// and each pipeline run's services in `/dev/shm` (they run one at a time).
fn check_memory(plan: &Plan, jobs: usize) -> anyhow::Result<()> {
    let pipeline = plan.runner == Runner::Launch;
    let mut runs = Vec::new();
    for spec in &plan.runs {
        if pipeline {
            let what = format!("rewsac experiment, run {}", spec.name);
            crate::preflight::check_shared_memory(&what, &spec.config)?;
        }
        let footprints = crate::preflight::footprints(&spec.config, pipeline)?;
        let touched: u128 = footprints.iter().map(|(_, f)| f.touched()).sum();
        runs.push((touched, spec.name.as_str(), footprints));
    }
    runs.sort_by_key(|r| std::cmp::Reverse(r.0));
    let largest: Vec<_> = runs.iter().take(jobs).map(|r| r.2.clone()).collect();
    let names: Vec<&str> = runs.iter().take(jobs).map(|r| r.1).collect();
    let what = format!("rewsac experiment, {} at a time ({})", jobs, names.join(", "));
    crate::preflight::check_runs(&what, &largest)
}

/// A line above the bar, or on stderr when there is no bar (not a terminal).
fn say(bar: &ProgressBar, line: impl AsRef<str>) {
    match bar.is_hidden() {
        true => eprintln!("{}", line.as_ref()),
        false => bar.println(line),
    }
}

fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    let style = ProgressStyle::with_template("{bar:30} {pos}/{len} env steps  ETA {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

/// The env steps of the grid done so far: whole finished runs, and what the others logged.
fn steps_done(plan: &Plan, finished: &[bool]) -> u64 {
    plan.runs
        .iter()
        .zip(finished)
        .map(|(r, &done)| {
            let steps = r.config.run.steps;
            if done { steps } else { env_steps_of(&r.dir).min(steps) }
        })
        .sum()
}

/// The env steps a run has logged (its last `train.jsonl` row; 0 before the first).
fn env_steps_of(dir: &Path) -> u64 {
    let text = std::fs::read_to_string(dir.join("metrics/train.jsonl")).unwrap_or_default();
    text.lines()
        .rev()
        .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .and_then(|row| row["env_step"].as_u64())
        .unwrap_or(0)
}

/// A finished run's final evaluation, from its `summary.json`.
fn result_line(dir: &Path) -> String {
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default();
    let Ok(s) = serde_json::from_str::<serde_json::Value>(&summary) else {
        return "no summary.json".into();
    };
    let f = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    format!(
        "eval return {:.1} ± {:.1} after {} env steps, {:.0} s",
        f("final_eval_return_mean"),
        f("final_eval_return_std"),
        s["env_steps"],
        f("wall_s")
    )
}
