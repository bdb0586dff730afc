//! `rewsac launch`: the pipeline. Validates the whole config, writes the run directory,
//! starts the actors, the model-trainer, weight-meta and the learner, takes them through the
//! start barrier, shows one status line, and stops everything cleanly: on Ctrl-C or
//! SIGTERM, and when a process dies (reporting which, how, and its last log lines). No child
//! and no shared memory of the run outlives it.

mod diagnosis;
mod link;
mod processes;
pub use processes::plan as pipeline_processes;
mod status;

use std::path::Path;
use std::process::{ExitCode, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::Context;
use rewsac_common::config::{Config, PipelineMode, load_resolved};
use rewsac_common::pipeline::cleanup;
use rewsac_common::pipeline::context::topology;
use rewsac_common::pipeline::control::{Command, Heartbeat, ProcessState};
use rewsac_common::train::segments::{self, Segment};
use rewsac_common::train::{RunDir, Summary};

use crate::config_args::ConfigArgs;
use diagnosis::{describe, hang_details, hung_peer, signal_hint};
use link::Link;
use processes::Spec;
use status::Status;

/// Arguments of `rewsac launch`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Actor processes (default: one per core; actor i is pinned to core i mod cores).
    #[arg(long)]
    actors: Option<usize>,
    /// `sync`: lockstep Algorithm 1, bit-identical to `rewsac train` of the same config.
    #[arg(long)]
    mode: Option<String>,
    /// `async` mode: how many iterations old an input may be.
    #[arg(long)]
    max_staleness: Option<u64>,
    /// Continue the pipeline run in this directory from the newest iteration of which every
    /// process wrote its checkpoint part (its config.toml is used; a `sync` run continues bit-exactly).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["algo", "task", "seed", "steps", "preset", "config", "sets", "run_dir", "actors", "mode", "max_staleness"])]
    resume: Option<std::path::PathBuf>,
}

/// How long stopped processes get to exit before they are killed.
const GRACE: Duration = Duration::from_secs(10);

/// Runs `rewsac launch`: 0 when the run finished, 130 when interrupted, 1 when a process
/// failed.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut extra = vec![format!("pipeline.actors={}", args.actors.unwrap_or(cores))];
    if let Some(mode) = &args.mode {
        extra.push(format!("pipeline.mode={mode}"));
    }
    if let Some(staleness) = args.max_staleness {
        extra.push(format!("pipeline.max_staleness={staleness}"));
    }
    let (config, dir) = match &args.resume {
        Some(dir) => {
            let config = load_resolved(&RunDir::at(dir).config_path())
                .with_context(|| format!("{} is not a run directory to resume", dir.display()))?;
            (config, dir.clone())
        }
        None => args.config.resolve(&extra)?,
    };
    let what = format!("rewsac launch {}", dir.display());
    crate::preflight::check_runs(&what, &[crate::preflight::footprints(&config, true)?])?;
    let shared = crate::preflight::check_shared_memory(&what, &config)?;
    // Held until the supervisor ends: its processes write this run, nobody else.
    let _lock = RunDir::at(&dir).lock()?;
    let mut specs = processes::plan(&config, cores);
    let bin_dir = processes::binary_dir()?;
    processes::check_binaries(&specs, &bin_dir)?;
    let (run_dir, from_step) = match &args.resume {
        Some(_) => {
            let run_dir = RunDir::at(&dir);
            let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
            let (at, passed_over) = rewsac_common::pipeline::parts::latest_intact(&run_dir, &names);
            for (iteration, why) in &passed_over {
                eprintln!("rewsac launch: passing over iteration {iteration}'s checkpoint: {why}");
            }
            let Some(at) = at else {
                if !passed_over.is_empty() {
                    anyhow::bail!(
                        "every checkpoint of {} has a damaged part (above): start the run again \
                         in a new directory",
                        dir.display()
                    );
                }
                anyhow::bail!(
                    "{} has no iteration of which every process wrote its checkpoint part (they write one every checkpoint.every = {} env steps)",
                    dir.display(),
                    config.checkpoint.every
                );
            };
            eprintln!("rewsac launch: resuming {} after iteration {at}", dir.display());
            specs.iter_mut().for_each(|s| s.resume_at(at));
            (run_dir, at * config.pipeline.steps_per_iteration())
        }
        None => (RunDir::create(&dir, &config)?, 0),
    };
    segments::append(&run_dir, &Segment::here(from_step, env!("REWSAC_BUILD")))?;
    std::fs::create_dir_all(run_dir.logs_dir())?;
    let run_id = run_id(&dir);
    eprintln!(
        "rewsac launch: {} on {}, seed {}, {} env steps, {} actors, {} processes, {} of shared memory -> {} (run id {run_id}, {})",
        config.run.algo.name(),
        config.run.task,
        config.run.seed,
        config.run.steps,
        config.pipeline.actors,
        specs.len(),
        rewsac_common::train::footprint::bytes(shared),
        dir.display(),
        env!("REWSAC_BUILD"),
    );
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(supervise(&config, &specs, &bin_dir, &run_dir, &run_id))
}

/// The run id: the run directory's name (letters, digits and `-`) and this process's id.
fn run_id(dir: &Path) -> String {
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let clean: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '-' }).take(48).collect();
    format!("{clean}-{}", std::process::id())
}

/// One child and what is known of it.
struct Child {
    spec: Spec,
    pid: u32,
    beat: Option<Heartbeat>,
    exited: Option<ExitStatus>,
    /// When its iteration count last grew (or it started).
    advanced: Instant,
}

/// How the supervision ended.
enum Outcome {
    Finished,
    Interrupted,
    /// A process exited with an error; with the process it was waiting on, if one was hung
    /// (its index and what was seen of it then).
    Died(usize, Option<(usize, String)>),
    Failed(anyhow::Error),
}

/// The processes' exits as they come: index and status.
type Exits = tokio::sync::mpsc::UnboundedReceiver<(usize, ExitStatus)>;

/// The supervisor's SIGINT (Ctrl-C) and SIGTERM.
struct Signals {
    interrupt: tokio::signal::unix::Signal,
    terminate: tokio::signal::unix::Signal,
}

impl Signals {
    fn new() -> anyhow::Result<Self> {
        use tokio::signal::unix::{SignalKind, signal};
        let handle = |kind| signal(kind).context("cannot handle SIGINT and SIGTERM");
        Ok(Self {
            interrupt: handle(SignalKind::interrupt())?,
            terminate: handle(SignalKind::terminate())?,
        })
    }
}

async fn supervise(
    config: &Config,
    specs: &[Spec],
    bin_dir: &Path,
    run_dir: &RunDir,
    run_id: &str,
) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    // Handled from before the first process starts: a signal in the next milliseconds stops
    // the run as any other, instead of ending the supervisor by its default action.
    let mut signals = Signals::new()?;
    let mut link = Link::open(topology(config, run_id))?;
    let (exit_tx, mut exits) = tokio::sync::mpsc::unbounded_channel();
    let mut children = Vec::new();
    let mut outcome = None;
    for spec in specs {
        match processes::spawn(spec, bin_dir, run_dir.root(), run_id) {
            Ok(mut child) => {
                let pid = child.id().unwrap_or_default();
                let (tx, index) = (exit_tx.clone(), children.len());
                tokio::spawn(async move {
                    if let Ok(status) = child.wait().await {
                        let _ = tx.send((index, status));
                    }
                });
                let advanced = Instant::now();
                children.push(Child {
                    spec: spec.clone(),
                    pid,
                    beat: None,
                    exited: None,
                    advanced,
                });
            }
            Err(e) => {
                outcome = Some(Outcome::Failed(e));
                break;
            }
        }
    }
    let outcome = match outcome {
        Some(o) => o,
        None => {
            let running = (&mut link, &mut exits, &mut children[..]);
            watch(config, run_dir, running, &mut signals, started).await
        }
    };
    stop_all(&mut link, &mut exits, &mut children).await;
    let closed = link.close();
    // Whatever happened, no shared memory of the run outlives it.
    let removed = cleanup::remove(run_id);
    tracing::debug!("removed {removed} shared-memory files of run {run_id}");
    closed?;
    finish(outcome, config, run_dir, &children, started)
}

/// Takes the processes through the start barrier and watches them until the run ends, one
/// dies, or the supervisor is interrupted.
async fn watch(
    config: &Config,
    run_dir: &RunDir,
    (link, exits, children): (&mut Link, &mut Exits, &mut [Child]),
    signals: &mut Signals,
    started: Instant,
) -> Outcome {
    let mut tick = tokio::time::interval(Duration::from_millis(500));
    let mut status = match Status::new(config, run_dir) {
        Ok(s) => s,
        Err(e) => return Outcome::Failed(e),
    };
    let deadline = Duration::from_secs_f64(config.pipeline.deadline_s);
    let mut stage = ProcessState::Ready;
    let mut stage_since = Instant::now();
    loop {
        tokio::select! {
            Some(beat) = link.heartbeats.recv() => {
                if let Some(c) = children.iter_mut().find(|c| c.spec.name == beat.process) {
                    if c.beat.as_ref().is_none_or(|b| beat.iterations > b.iterations || beat.state != b.state) {
                        c.advanced = Instant::now();
                    }
                    c.beat = Some(beat);
                }
                let all = |s: ProcessState| children.iter().all(|c| c.beat.as_ref().is_some_and(|b| b.state == s));
                if stage == ProcessState::Ready && all(ProcessState::Ready) {
                    link.send(Command::Connect);
                    (stage, stage_since) = (ProcessState::Connected, Instant::now());
                } else if stage == ProcessState::Connected && all(ProcessState::Connected) {
                    link.send(Command::Start);
                    (stage, stage_since) = (ProcessState::Running, Instant::now());
                }
            }
            Some((index, code)) = exits.recv() => {
                children[index].exited = Some(code);
                // A process exits 0 only after finishing its run (its `Done` heartbeat may
                // still be on its way).
                if !code.success() {
                    let hung = hung_peer(children, index, config.pipeline.deadline_s)
                        .map(|h| (h, hang_details(&children[h])));
                    return Outcome::Died(index, hung);
                }
                if children.iter().all(|c| c.exited.is_some()) {
                    let rows = status_rows(children);
                    if let Err(e) = status.tick(&rows, started, true) {
                        tracing::warn!("cannot write metrics/pipeline.jsonl: {e}");
                    }
                    return Outcome::Finished;
                }
            }
            _ = signals.interrupt.recv() => return Outcome::Interrupted,
            _ = signals.terminate.recv() => return Outcome::Interrupted,
            _ = tick.tick() => {
                if stage != ProcessState::Running && stage_since.elapsed() > deadline {
                    // Those that have not yet reported the state the barrier waits for.
                    let waiting: Vec<&str> = children.iter()
                        .filter(|c| c.beat.as_ref().map(|b| b.state) != Some(stage))
                        .map(|c| c.spec.name.as_str()).collect();
                    return Outcome::Failed(anyhow::anyhow!(
                        "the processes did not all start within pipeline.deadline_s = {} s (waiting for {})",
                        config.pipeline.deadline_s, waiting.join(", ")));
                }
                if let Err(e) = status.tick(&status_rows(children), started, false) {
                    tracing::warn!("cannot write metrics/pipeline.jsonl: {e}");
                }
            }
        }
    }
}

fn status_rows(children: &[Child]) -> Vec<status::Row<'_>> {
    children
        .iter()
        .map(|c| (c.spec.name.as_str(), c.pid, c.beat.as_ref(), c.exited.is_none()))
        .collect()
}

/// Tells every process still running to stop, gives it [`GRACE`] to exit, kills what is
/// left and reaps everything.
async fn stop_all(link: &mut Link, exits: &mut Exits, children: &mut [Child]) {
    link.send(Command::Stop);
    for c in children.iter().filter(|c| c.exited.is_none()) {
        processes::signal(c.pid, libc::SIGTERM);
        // A stopped process acts on SIGTERM only once it runs again.
        processes::signal(c.pid, libc::SIGCONT);
    }
    let until = tokio::time::Instant::now() + GRACE;
    for kill in [false, true] {
        while children.iter().any(|c| c.exited.is_none()) {
            match tokio::time::timeout_at(
                until + if kill { GRACE } else { Duration::ZERO },
                exits.recv(),
            )
            .await
            {
                Ok(Some((index, code))) => children[index].exited = Some(code),
                _ => break,
            }
        }
        if !kill {
            for c in children.iter().filter(|c| c.exited.is_none()) {
                eprintln!(
                    "rewsac launch: {} did not stop within {GRACE:?}; killing it",
                    c.spec.name
                );
                processes::signal(c.pid, libc::SIGKILL);
            }
        }
    }
}

fn finish(
    outcome: Outcome,
    config: &Config,
    run_dir: &RunDir,
    children: &[Child],
    started: Instant,
) -> anyhow::Result<ExitCode> {
    match outcome {
        Outcome::Finished => {
            let summary = merge_summary(config, run_dir, started)?;
            crate::train::print_result(&summary, run_dir.root());
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Interrupted => {
            eprintln!(
                "rewsac launch: interrupted; every process is stopped. Continue with: rewsac launch --resume {}",
                run_dir.root().display()
            );
            Ok(ExitCode::from(130))
        }
        Outcome::Died(index, Some((hung, details))) => {
            let (c, h) = (&children[index], &children[hung]);
            eprintln!(
                "rewsac launch: {} (pid {}) is hung: {details}; {} gave up waiting for it and \
                 every process was stopped. Look at {}: its log is {}. {}'s last lines:\n{}",
                h.spec.name,
                h.pid,
                c.spec.name,
                h.spec.name,
                run_dir.logs_dir().join(format!("{}.log", h.spec.name)).display(),
                c.spec.name,
                processes::last_lines(run_dir.root(), &c.spec.name, 5)
            );
            Ok(ExitCode::FAILURE)
        }
        Outcome::Died(index, None) => {
            let c = &children[index];
            let at = c.beat.as_ref().map_or(0, |b| b.iterations);
            eprintln!(
                "rewsac launch: {} (pid {}) {} after {at} iterations; the other processes were \
                 stopped. {}Its last lines:\n{}",
                c.spec.name,
                c.pid,
                describe(c.exited),
                signal_hint(c.exited).unwrap_or_default(),
                processes::last_lines(run_dir.root(), &c.spec.name, 10)
            );
            for other in children.iter().filter(|o| o.pid != c.pid) {
                tracing::info!("{} {}", other.spec.name, describe(other.exited));
            }
            Ok(ExitCode::FAILURE)
        }
        Outcome::Failed(e) => Err(e),
    }
}

/// `summary.json`: the learner's summary with this launch's build and wall time, and the
/// checksums of the ensemble (model-trainer) and the weight network (weight-meta).
fn merge_summary(config: &Config, run_dir: &RunDir, started: Instant) -> anyhow::Result<Summary> {
    let read = |name: &str| -> anyhow::Result<serde_json::Value> {
        let path = run_dir.checkpoints_dir().join(format!("{name}.json"));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Ok(serde_json::from_str(&text)?)
    };
    let mut summary: Summary = serde_json::from_value(read("learner")?)?;
    summary.build = env!("REWSAC_BUILD").to_string();
    summary.wall_s = started.elapsed().as_secs_f64();
    summary.gemm_kernels = segments::kernels(&segments::read(run_dir)?);
    let field = |v: &serde_json::Value, key: &str| v[key].as_str().map(str::to_string);
    if let Ok(model) = read("model-trainer") {
        summary.checksums.ensemble = field(&model, "ensemble");
    }
    if let Ok(meta) = read("weight-meta") {
        let master = field(&meta, "weights");
        // In `async` mode the learner may end before it takes weight-meta's last snapshot.
        if config.pipeline.mode == PipelineMode::Async {
            summary.checksums.weights = master;
        } else if master != summary.checksums.weights {
            anyhow::bail!(
                "the learner's weight network ({:?}) differs from weight-meta's ({master:?}): the \
                 processes diverged",
                summary.checksums.weights
            );
        }
    }
    run_dir.write_summary(&summary)?;
    Ok(summary)
}
