//! `rewsac experiment FILE --status`: one line per run of the grid, from the experiment's
//! directory and, for a grid submitted to Slurm, from `squeue`: pending, queued or running
//! in Slurm, running here, interrupted (with a checkpoint), requeued n times, finished (with
//! its result, and a warning when it was resumed on another GEMM kernel), or failed (with the
//! log's last line).

use std::path::Path;

use rewsac_common::train::RunDir;
use rewsac_common::train::segments;

use super::plan::{Plan, RunSpec, State};
use super::{env_steps_of, result_line, slurm};

/// Prints the grid's status; returns how many runs are finished.
///
/// # Errors
/// If a run's directory cannot be read, or holds a run of another config.
pub fn print(plan: &Plan) -> anyhow::Result<usize> {
    let submissions = slurm::submissions(plan)?;
    let queued = slurm::queued(&submissions);
    let width = plan.runs.iter().map(|r| r.name.len()).max().unwrap_or(0);
    let mut finished = 0;
    for (i, spec) in plan.runs.iter().enumerate() {
        let slurm_state = queued.iter().find(|q| q.0 == i);
        let line = describe(plan, spec, slurm_state)?;
        finished += usize::from(line.starts_with("finished"));
        println!("{i:>3}  {:<width$}  {line}", spec.name);
    }
    let jobs: Vec<&str> = submissions.iter().map(|s| s.job_id.as_str()).collect();
    println!(
        "{finished} of {} runs finished{}",
        plan.runs.len(),
        if jobs.is_empty() {
            String::new()
        } else {
            format!("; slurm job arrays {}", jobs.join(", "))
        }
    );
    Ok(finished)
}

/// One run's status line (after its name).
fn describe(
    plan: &Plan,
    spec: &RunSpec,
    slurm_state: Option<&(usize, String, String)>,
) -> anyhow::Result<String> {
    let logs = plan.out.join("logs");
    let restarts = restarts(&logs.join(format!("{}.log", spec.name)));
    let requeued = match restarts {
        0 => String::new(),
        n => format!(", requeued {n} time{}", if n == 1 { "" } else { "s" }),
    };
    let steps = format!("{}/{} env steps", env_steps_of(&spec.dir), spec.config.run.steps);
    let line = match spec.state()? {
        State::Finished => {
            let kernels = segments::kernels(&segments::read(&RunDir::at(&spec.dir))?);
            let mixed = if kernels.len() > 1 {
                format!(
                    "; resumed on another GEMM kernel ({}): not bit-identical to an uninterrupted run",
                    kernels.join(" → ")
                )
            } else {
                String::new()
            };
            format!("finished: {}{requeued}{mixed}", result_line(&spec.dir))
        }
        State::Elsewhere => format!("running: {steps}{requeued}"),
        state => {
            let failed = std::fs::read_to_string(logs.join(format!("{}.failed", spec.name)));
            match (failed, slurm_state) {
                (_, Some((_, s, reason))) if slurm::is_active(s) => {
                    let at = if state == State::Interrupted {
                        format!(", at {steps}")
                    } else {
                        String::new()
                    };
                    let why = if reason.is_empty() || reason == "None" {
                        String::new()
                    } else {
                        format!(" ({reason})")
                    };
                    format!("slurm {}{why}{at}{requeued}", s.to_lowercase())
                }
                (Ok(text), _) => format!("failed with {}", text.trim()),
                (_, _) if state == State::Interrupted => {
                    format!("interrupted at {steps} (checkpoint kept){requeued}")
                }
                _ => "pending".to_string(),
            }
        }
    };
    Ok(line)
}

/// How many times the run was started again by Slurm: the restart count of the log's last
/// start line (`== rewsac … (slurm job J, restart N)`).
fn restarts(log: &Path) -> u32 {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    (text.lines().rev())
        .filter(|l| l.starts_with("== rewsac"))
        .find_map(|l| l.split(", restart ").nth(1)?.trim_end_matches(')').parse().ok())
        .unwrap_or(0)
}
