//! `rewsac experiment FILE --run I`: one run of the grid, by its index (what a Slurm array
//! task executes). It resumes from the run's checkpoint when there is one, exits 0 at once when
//! the run has finished, and on SIGTERM or SIGINT has the run write its checkpoint; under
//! Slurm it then requeues its own job (`scontrol requeue`), so a run cut by its time limit or
//! by preemption goes on later from where it stopped. Run directories are named by algorithm,
//! task, variant and seed, never by job id, so the requeued task finds the checkpoint.
//!
//! Each start is logged in `logs/<run>.log` with the job and its restart count; a failure
//! leaves `logs/<run>.failed` (the exit status and the log's last line) for `--status`.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use rewsac_common::train::segments;

use super::plan::{Plan, State};
use super::{EX_TEMPFAIL, slurm, start};

/// Runs grid run `index` of `plan` (from experiment file `file`) in the foreground.
///
/// # Errors
/// If the index is out of range, the file changed since it was submitted, or the run cannot
/// be started.
pub fn run(plan: &Plan, file: &std::path::Path, index: usize) -> anyhow::Result<ExitCode> {
    let Some(spec) = plan.runs.get(index) else {
        anyhow::bail!(
            "--run {index}: the grid of {} has {} runs, 0 to {}",
            file.display(),
            plan.runs.len(),
            plan.runs.len().saturating_sub(1)
        );
    };
    let frozen = slurm::submitted_file(plan);
    if let Ok(submitted) = std::fs::read_to_string(&frozen) {
        let now = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read the experiment file {}", file.display()))?;
        if now != submitted {
            anyhow::bail!(
                "{} changed after the grid was submitted ({} is the submitted file): refusing \
                 to run {} with other settings; restore the file, or cancel the jobs and submit again",
                file.display(),
                frozen.display(),
                spec.name
            );
        }
    }
    let logs = plan.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let failed_marker = logs.join(format!("{}.failed", spec.name));
    let state = spec.state()?;
    match state {
        State::Finished => {
            eprintln!("rewsac experiment: {} has finished; nothing to do", spec.name);
            return Ok(ExitCode::SUCCESS);
        }
        State::Elsewhere => {
            eprintln!("rewsac experiment: {} is being run by another process", spec.name);
            return Ok(ExitCode::from(EX_TEMPFAIL));
        }
        State::Interrupted | State::Fresh => {}
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the SIGTERM/SIGINT handler")?;
    let _ = std::fs::remove_file(&failed_marker);
    let job = slurm_job();
    let note = job.as_ref().map(|(id, restarts)| format!(" (slurm job {id}, restart {restarts})"));
    let resume = state == State::Interrupted;
    let mut child = start(spec, plan.runner, resume, None, &logs, note.as_deref().unwrap_or(""))?;
    eprintln!(
        "rewsac experiment: {} {}{}",
        if resume { "resumed" } else { "started" },
        spec.name,
        note.as_deref().unwrap_or("")
    );
    let mut signalled = false;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if stop.load(Ordering::Relaxed) && !signalled {
            signalled = true;
            // SAFETY: kill(2) on a child not yet reaped.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if status.success() {
        eprintln!("rewsac experiment: finished {}", spec.name);
        return Ok(ExitCode::SUCCESS);
    }
    if status.code() == Some(130) {
        eprintln!("rewsac experiment: interrupted {} (checkpoint written)", spec.name);
        if let Some((id, _)) = &job {
            requeue(id);
        }
        return Ok(ExitCode::from(130));
    }
    let log = logs.join(format!("{}.log", spec.name));
    let last = crate::tail::last_lines(&log, 1);
    let text = format!("{status}: {}\n", last.trim());
    std::fs::write(&failed_marker, &text)
        .with_context(|| format!("cannot write {}", failed_marker.display()))?;
    eprintln!(
        "rewsac experiment: run {} failed ({status}); the end of {}:\n{}",
        spec.name,
        log.display(),
        crate::tail::last_lines(&log, 15)
    );
    Ok(ExitCode::FAILURE)
}

/// This process's Slurm job ([`segments::slurm_job`]) and its restart count.
fn slurm_job() -> Option<(String, u32)> {
    let restarts = std::env::var("SLURM_RESTART_COUNT").ok().and_then(|n| n.parse().ok());
    Some((segments::slurm_job()?, restarts.unwrap_or(0)))
}

/// Asks Slurm to run job `id` again: its time limit or a preemption stopped it. When the
/// signal came from a requeue or a cancel already, Slurm refuses, which is said and harmless.
fn requeue(id: &str) {
    match std::process::Command::new("scontrol").args(["requeue", id]).output() {
        Ok(out) if out.status.success() => {
            eprintln!("rewsac experiment: requeued slurm job {id}; it resumes from the checkpoint")
        }
        Ok(out) => eprintln!(
            "rewsac experiment: scontrol requeue {id}: {} (the job is ending or already requeued)",
            String::from_utf8_lossy(&out.stderr).trim()
        ),
        Err(e) => eprintln!("rewsac experiment: cannot run scontrol requeue {id}: {e}"),
    }
}
