//! The child processes of a launch: which run, how each is started (actors pinned one per
//! core), signalled, reaped, and what its last log lines say.

use std::path::{Path, PathBuf};
use std::process::Stdio;

use anyhow::Context;
use rewsac_common::config::Config;

/// One process of the run.
#[derive(Debug, Clone)]
pub struct Spec {
    /// `actor-<id>`, `model-trainer`, `weight-meta` or `learner`.
    pub name: String,
    /// Its binary's file name.
    binary: &'static str,
    /// Extra arguments.
    extra: Vec<String>,
    /// The core to pin it to.
    core: Option<usize>,
}

impl Spec {
    /// Starts the process from its checkpoint part of iteration `at`.
    pub fn resume_at(&mut self, at: u64) {
        self.extra.extend(["--resume-at".to_string(), at.to_string()]);
    }
}

/// The processes `config` needs: its actors, the learner, and the model-trainer (PE-SAC,
/// ReW-PE-SAC) and weight-meta (ReW-PE-SAC learning weights).
pub fn plan(config: &Config, cores: usize) -> Vec<Spec> {
    let mut specs: Vec<Spec> = (0..config.pipeline.actors)
        .map(|i| Spec {
            name: format!("actor-{i}"),
            binary: "rewsac-actor",
            extra: vec!["--actor-id".into(), i.to_string()],
            core: Some(i % cores.max(1)),
        })
        .collect();
    let role =
        |name: &str, binary| Spec { name: name.into(), binary, extra: Vec::new(), core: None };
    if config.run.algo.is_model_based() {
        specs.push(role("model-trainer", "rewsac-model-trainer"));
    }
    if rewsac_common::train::schedule::learns_weights(config) {
        specs.push(role("weight-meta", "rewsac-weight-meta"));
    }
    specs.push(role("learner", "rewsac-learner"));
    specs
}

/// The directory of the process binaries: next to this executable.
pub fn binary_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find this executable's path")?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

/// Checks that every binary of `specs` is in `dir`.
///
/// # Errors
/// Naming the first one missing and how to build it.
pub fn check_binaries(specs: &[Spec], dir: &Path) -> anyhow::Result<()> {
    for spec in specs {
        let path = dir.join(spec.binary);
        if !path.is_file() {
            anyhow::bail!(
                "{} is missing; build the pipeline's binaries with `cargo build --release --workspace --bins` \
                 (deploy/launch.sh does)",
                path.display()
            );
        }
    }
    Ok(())
}

/// Starts `spec` for run `run_id` in `run_dir`, its stdout and stderr to
/// `logs/<name>.stderr`.
///
/// # Errors
/// If the log file cannot be made or the binary cannot start.
pub fn spawn(
    spec: &Spec,
    dir: &Path,
    run_dir: &Path,
    run_id: &str,
) -> anyhow::Result<tokio::process::Child> {
    let log = std::fs::File::create(run_dir.join("logs").join(format!("{}.stderr", spec.name)))?;
    let mut command = tokio::process::Command::new(dir.join(spec.binary));
    command
        .arg("--run-dir")
        .arg(run_dir)
        .args(["--run-id", run_id])
        .args(&spec.extra)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .env(rewsac_common::pipeline::cleanup::SUPERVISOR_PID, std::process::id().to_string())
        .kill_on_drop(true);
    let core = spec.core;
    // SAFETY: between fork and exec only async-signal-safe calls: prctl, CPU_SET on a local
    // set and sched_setaffinity.
    unsafe {
        command.pre_exec(move || {
            // A supervisor that dies, however it dies (SIGKILL included), takes its processes
            // with it: each is sent SIGTERM and stops as on the supervisor's own signal.
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            if let Some(core) = core {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(core, &mut set);
                // A core that does not exist (fewer than the plan assumed) leaves it unpinned.
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            }
            Ok(())
        });
    }
    command.spawn().with_context(|| format!("cannot start {}", spec.name))
}

/// Sends `signal` to process `pid` (if it still exists).
pub fn signal(pid: u32, signal: i32) {
    // SAFETY: kill(2) with a pid of our own child; a reaped pid makes it fail harmlessly.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

/// The last `n` lines of `name`'s log and stderr files.
pub fn last_lines(run_dir: &Path, name: &str, n: usize) -> String {
    let mut out = String::new();
    for file in [format!("{name}.log"), format!("{name}.stderr")] {
        let path = run_dir.join("logs").join(&file);
        let tail = crate::tail::last_lines(&path, n);
        if tail.is_empty() {
            continue;
        }
        let shown = tail.lines().count();
        out.push_str(&format!("  --- {} (last {shown} lines)\n{tail}", path.display()));
    }
    out
}

/// CPU seconds (user + system) process `pid` has used, from `/proc`.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Some(ticks / hz)
}
