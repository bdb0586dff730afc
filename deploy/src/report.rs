//! `rewsac report EXPERIMENT_DIR`: the paper's table from an experiment's run directories. Per
//! task and algorithm (with its variant), the final performance: the evaluation return averaged
//! over each run's last 5000 env steps (the paper's Table 1), as mean ± std over seeds.
//! Written to `report/table.md` and `report/table.csv`, and printed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use rewsac_common::config::load_resolved;
use rewsac_common::train::RunDir;

/// The env steps at the end of a run over which the final performance is averaged.
pub const FINAL_WINDOW: u64 = 5000;

/// Arguments of `rewsac report`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's directory (`rewsac experiment`'s `--out`).
    dir: PathBuf,
}

/// One run's final performance.
#[derive(Debug, Clone)]
struct RunResult {
    task: String,
    /// The algorithm, with the variant's name if the run has one.
    label: String,
    seed: u64,
    /// The mean evaluation return over the final window.
    final_return: f64,
    finished: bool,
    /// The task's place in `rewsac tasks` and the algorithm's in [`Algo`](rewsac_common::config::Algo).
    order: (usize, usize),
}

/// Writes and prints the experiment's table.
///
/// # Errors
/// If the directory holds no run with an evaluation, or a run's files cannot be read.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let results = collect(&args.dir)?;
    if results.is_empty() {
        anyhow::bail!(
            "{} holds no run with an evaluation; give the directory of `rewsac experiment --out`",
            args.dir.display()
        );
    }
    let (markdown, csv) = tables(&results);
    let out = args.dir.join("report");
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("table.md"), &markdown)?;
    std::fs::write(out.join("table.csv"), &csv)?;
    print!("{markdown}");
    eprintln!("rewsac report: {} and table.csv", out.join("table.md").display());
    Ok(())
}

/// Every run directory under `dir` that has evaluations, sorted by name.
fn collect(dir: &Path) -> anyhow::Result<Vec<RunResult>> {
    let task_order: Vec<String> =
        rewsac_common::env::task_infos()?.into_iter().map(|i| i.name.to_string()).collect();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the experiment directory {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("config.toml").exists())
        .collect();
    entries.sort();
    let mut results = Vec::new();
    for path in entries {
        let run = RunDir::at(&path);
        let config = load_resolved(&run.config_path())?;
        let evals = std::fs::read_to_string(run.metrics_path("eval")).unwrap_or_default();
        let from = config.run.steps.saturating_sub(FINAL_WINDOW);
        let window: Vec<f64> = evals
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|r| r["env_step"].as_u64().is_some_and(|s| s >= from))
            .filter_map(|r| r["return_mean"].as_f64())
            .collect();
        if window.is_empty() {
            continue;
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let algo = config.run.algo.name();
        // `<algo>-<task>[-<variant>]-seed<seed>`, as `rewsac experiment` names runs.
        let variant = name
            .strip_prefix(&format!("{algo}-{}", config.run.task))
            .and_then(|rest| rest.strip_suffix(&format!("-seed{}", config.run.seed)))
            .unwrap_or("");
        results.push(RunResult {
            task: config.run.task.clone(),
            label: format!("{algo}{variant}"),
            seed: config.run.seed,
            final_return: window.iter().sum::<f64>() / window.len() as f64,
            finished: run.summary_path().exists(),
            order: (
                task_order.iter().position(|t| *t == config.run.task).unwrap_or(usize::MAX),
                config.run.algo as usize,
            ),
        });
    }
    // Tasks in the paper's order, algorithms as SAC, PE-SAC, ReW-PE-SAC, variants by name.
    results.sort_by(|a, b| (a.order, &a.label, a.seed).cmp(&(b.order, &b.label, b.seed)));
    Ok(results)
}

/// Mean and sample standard deviation (0 for one value).
fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = if xs.len() > 1 {
        xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// In order of first appearance.
fn distinct<'a>(items: impl Iterator<Item = &'a String>) -> Vec<&'a String> {
    let mut out: Vec<&String> = Vec::new();
    for item in items {
        if !out.contains(&item) {
            out.push(item);
        }
    }
    out
}

/// The Markdown table (a row per task, a column per algorithm) and the CSV (a row per task and
/// algorithm, with every seed's value).
fn tables(results: &[RunResult]) -> (String, String) {
    let tasks = distinct(results.iter().map(|r| &r.task));
    let labels = distinct(results.iter().map(|r| &r.label));
    let mut md = String::from(
        "Final performance: evaluation return averaged over the last 5000 env steps of each run, mean ± std over seeds (n seeds; * = a run not finished).\n\n| task |",
    );
    for l in &labels {
        let _ = write!(md, " {l} |");
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(labels.len()));
    md.push('\n');
    let mut csv = String::from("task,algo,n,mean,std,unfinished,seeds\n");
    for task in &tasks {
        let _ = write!(md, "| {task} |");
        for label in &labels {
            let cell: Vec<&RunResult> =
                results.iter().filter(|r| &r.task == *task && &r.label == *label).collect();
            if cell.is_empty() {
                md.push_str(" – |");
                continue;
            }
            let values: Vec<f64> = cell.iter().map(|r| r.final_return).collect();
            let (mean, std) = mean_std(&values);
            let unfinished = cell.iter().filter(|r| !r.finished).count();
            let mark = if unfinished > 0 { "*" } else { "" };
            let _ = write!(md, " {mean:.1} ± {std:.1} (n = {}){mark} |", values.len());
            let seeds: Vec<String> =
                cell.iter().map(|r| format!("{}:{}", r.seed, r.final_return)).collect();
            let _ = writeln!(
                csv,
                "{task},{label},{},{mean},{std},{unfinished},{}",
                values.len(),
                seeds.join(" ")
            );
        }
        md.push('\n');
    }
    (md, csv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(task: &str, label: &str, seed: u64, final_return: f64) -> RunResult {
        RunResult {
            task: task.into(),
            label: label.into(),
            seed,
            final_return,
            finished: true,
            order: (0, 0),
        }
    }

    #[test]
    fn the_table_has_a_row_per_task_and_the_sample_std_over_seeds() {
        let results = [
            result("Hopper", "sac", 1, 1.0),
            result("Hopper", "sac", 2, 3.0),
            result("Hopper", "pe-sac", 1, 10.0),
            result("Swimmer", "sac", 1, 5.0),
        ];
        let (md, csv) = tables(&results);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[2], "| task | sac | pe-sac |");
        assert_eq!(lines[4], "| Hopper | 2.0 ± 1.4 (n = 2) | 10.0 ± 0.0 (n = 1) |");
        assert_eq!(lines[5], "| Swimmer | 5.0 ± 0.0 (n = 1) | – |");
        assert!(csv.contains("Hopper,sac,2,2,1.4142135623730951,0,1:1 2:3\n"), "{csv}");
    }
}
