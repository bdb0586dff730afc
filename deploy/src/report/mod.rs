//! `rewsac report EXPERIMENT_DIR [MORE_DIRS…]`: the paper's table and figures from the run
//! directories of one experiment or several (a comparison that spans grids, such as the model
//! depth's 2-layer runs beside another grid's 4-layer ones), into `EXPERIMENT_DIR/report/`. The table: per task and algorithm (with its
//! variant), the final performance, the evaluation return averaged over each run's last 5000
//! env steps (the paper's Table 1), as mean ± std over seeds, and Welch's t-tests of the
//! orderings the paper claims (`table.md`, `table.csv`, and printed). The figures, per task: learning curves (`curves-<task>.png`), the real-sample
//! critic loss (`critic-loss-<task>.png`), and ReW-PE-SAC's weight quartiles over training
//! (`weights-<task>.png`) and median weights by rollout depth and by `λ_e` over the final
//! window (`weight-by-depth-<task>.png`, `weight-by-temperature-<task>.png`); where model-based
//! runs differ in the depth of their ensemble, the learning curves by that depth
//! (`model-depth-<task>.png`). And `results.md`: all of it as a README's Results section, with
//! the machine, the date and the versions; `--readme FILE` writes that section into `FILE`.
//! A run of another length than most of the report's (a long run beside a grid) is a column
//! of its own, its label ending in its length (`rew-pe-sac-50k`).

mod figures;
mod results;
mod table;
mod welch;

pub(crate) use results::{machine, now_utc};

use std::path::{Path, PathBuf};

use anyhow::Context;
use rewsac_common::config::load_resolved;
use rewsac_common::train::RunDir;

/// The env steps at the end of a run over which the final performance is averaged.
pub const FINAL_WINDOW: u64 = 5000;

/// Arguments of `rewsac report`.
#[derive(clap::Args)]
pub struct Args {
    /// An experiment's directory (`rewsac experiment`'s `--out`): the report goes into its
    /// `report/`.
    dir: PathBuf,
    /// More experiment directories whose runs join the table and figures.
    more: Vec<PathBuf>,
    /// Also write the Results section into this Markdown file, between its lines
    /// `<!-- rewsac report: begin -->` and `<!-- rewsac report: end -->`.
    #[arg(long)]
    readme: Option<PathBuf>,
}

/// One run's final performance.
#[derive(Debug, Clone)]
pub(crate) struct RunResult {
    /// Its directory's name.
    run: String,
    /// Its directory.
    dir: PathBuf,
    task: String,
    /// The algorithm's name.
    algo: String,
    /// The algorithm, with the variant's name if the run has one.
    label: String,
    seed: u64,
    /// The env steps it was configured to run.
    steps: u64,
    /// The mean evaluation return over the final window.
    final_return: f64,
    /// Every evaluation: env step and mean return.
    evals: Vec<(u64, f64)>,
    /// The real-sample critic loss of every episode that has one: env step and loss.
    critic_loss: Vec<(u64, f64)>,
    /// ReW-PE-SAC's predicted weights: their 25, 50 and 75 % points by env step.
    weight_quartiles: [Vec<(u64, f64)>; 3],
    /// ReW-PE-SAC's median weight by depth `h` of the rollout, averaged over the final window.
    weight_by_depth: Vec<(u64, f64)>,
    /// ReW-PE-SAC's median weight of the probe sets by the index of their `λ_e` in
    /// `temperatures`, averaged over the final window.
    weight_by_temperature: Vec<(u64, f64)>,
    /// The probes' `λ_e`.
    temperatures: Vec<f64>,
    /// Hidden layers of the ensemble's members (model-based algorithms), for the model-depth
    /// figure.
    model_layers: Option<usize>,
    finished: bool,
    /// The build that finished the run (`summary.json`), if it did.
    build: Option<String>,
    /// The GEMM kernel it ran (`summary.json`), if it finished.
    gemm_kernel: Option<String>,
    /// The task's place in `rewsac tasks` and the algorithm's in [`Algo`](rewsac_common::config::Algo).
    order: (usize, usize),
}

impl RunResult {
    /// The grid cell the run fills: its task, label and seed.
    fn cell(&self) -> (&str, &str, u64) {
        (&self.task, &self.label, self.seed)
    }
}

/// Writes and prints the experiment's table.
///
/// # Errors
/// If the directory holds no run with an evaluation, or a run's files cannot be read.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let dirs: Vec<&Path> =
        std::iter::once(&args.dir).chain(&args.more).map(|d| d.as_path()).collect();
    let mut results = Vec::new();
    for dir in &dirs {
        results.extend(collect(dir)?);
    }
    // A run of another length than most (a long run beside a grid) is a cell of its own.
    let usual = usual_length(results.iter().map(|r| r.steps));
    for r in &mut results {
        r.label.push_str(&length_suffix(r.steps, usual));
    }
    for (i, run) in results.iter().enumerate() {
        if let Some(twin) = results[..i].iter().find(|r| r.cell() == run.cell()) {
            anyhow::bail!(
                "run {} is in both {} and {}: a grid cell counts once; leave one directory out",
                run.run,
                twin.dir.display(),
                run.dir.display()
            );
        }
    }
    if results.is_empty() {
        anyhow::bail!(
            "{} holds no run with an evaluation; give the directory of `rewsac experiment --out`",
            dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    results.sort_by(|a, b| (a.order, &a.label, a.seed).cmp(&(b.order, &b.label, b.seed)));
    let (markdown, csv) = table::tables(&results);
    let out = args.dir.join("report");
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("table.md"), &markdown)?;
    std::fs::write(out.join("table.csv"), &csv)?;
    print!("{markdown}");
    let figures = figures::draw_all(&results, &out)?;
    let header = results::header(&dirs, &results);
    let section = results::section(&header, &results, &markdown, &figures, &out);
    std::fs::write(out.join("results.md"), section)?;
    eprintln!(
        "rewsac report: {}, table.csv and results.md; figures: {}",
        out.join("table.md").display(),
        figures.iter().map(|(_, f)| f.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    if let Some(readme) = &args.readme {
        let base = readme.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let section = results::section(&header, &results, &markdown, &figures, base);
        results::write_into(readme, &section)?;
        eprintln!("rewsac report: the Results section of {} rewritten", readme.display());
    }
    Ok(())
}

/// The run length most of `steps` have (the shorter on a tie).
fn usual_length(steps: impl Iterator<Item = u64>) -> u64 {
    let mut counts = std::collections::BTreeMap::new();
    steps.for_each(|s| *counts.entry(s).or_insert(0usize) += 1);
    let most = counts.values().copied().max().unwrap_or(0);
    counts.into_iter().find(|&(_, n)| n == most).map_or(0, |(s, _)| s)
}

/// What a run of `steps` env steps adds to its label in a report whose runs mostly have
/// `usual`: nothing, or its length (`-50k`).
fn length_suffix(steps: u64, usual: u64) -> String {
    match (steps == usual, steps % 1000) {
        (true, _) => String::new(),
        (false, 0) => format!("-{}k", steps / 1000),
        (false, _) => format!("-{steps}"),
    }
}

/// The rows of a JSON-lines file (none if there is no such file).
pub(crate) fn jsonl(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// The rows of a run's metrics `stream` (none if it has no such file).
fn rows(run: &RunDir, stream: &str) -> Vec<serde_json::Value> {
    jsonl(&run.metrics_path(stream))
}

/// `(env_step, field)` of every row of a run's metrics `stream` where the field is a number.
fn series(run: &RunDir, stream: &str, field: &str) -> Vec<(u64, f64)> {
    rows(run, stream)
        .iter()
        .filter_map(|r| Some((r["env_step"].as_u64()?, r[field].as_f64()?)))
        .collect()
}

/// `(i, mean of field[i])` over the rows of `stream` from env step `from` on, where `field` is
/// an array of numbers (of the same length in every row).
fn profile(run: &RunDir, stream: &str, field: &str, from: u64) -> Vec<(u64, f64)> {
    let arrays: Vec<Vec<f64>> = rows(run, stream)
        .iter()
        .filter(|r| r["env_step"].as_u64().is_some_and(|s| s >= from))
        .filter_map(|r| r[field].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()))
        .collect();
    let width = arrays.iter().map(Vec::len).min().unwrap_or(0);
    (0..width)
        .map(|i| (i as u64, arrays.iter().map(|a| a[i]).sum::<f64>() / arrays.len() as f64))
        .collect()
}

/// Every run directory under `dir` that has evaluations, sorted by name. [`run`] orders the
/// runs of every directory together: tasks in the paper's order, algorithms as SAC, PE-SAC,
/// ReW-PE-SAC, variants by name.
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
        let from = config.run.steps.saturating_sub(FINAL_WINDOW);
        let evals = series(&run, "eval", "return_mean");
        let window: Vec<f64> =
            evals.iter().filter(|(step, _)| *step >= from).map(|(_, r)| *r).collect();
        if window.is_empty() {
            continue;
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let algo = config.run.algo.name();
        let summary: serde_json::Value = std::fs::read_to_string(run.summary_path())
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        // `<algo>-<task>[-<variant>]-seed<seed>`, as `rewsac experiment` names runs.
        let variant = name
            .strip_prefix(&format!("{algo}-{}", config.run.task))
            .and_then(|rest| rest.strip_suffix(&format!("-seed{}", config.run.seed)))
            .unwrap_or("");
        results.push(RunResult {
            run: name.clone(),
            dir: path.clone(),
            task: config.run.task.clone(),
            algo: algo.to_string(),
            label: format!("{algo}{variant}"),
            seed: config.run.seed,
            steps: config.run.steps,
            final_return: window.iter().sum::<f64>() / window.len() as f64,
            evals,
            critic_loss: series(&run, "episodes", "real_critic_loss"),
            weight_quartiles: ["weight_q25", "weight_q50", "weight_q75"]
                .map(|q| series(&run, "weights", q)),
            weight_by_depth: profile(&run, "weights", "median_weight_by_depth", from),
            weight_by_temperature: profile(&run, "probes", "median_weight", from),
            temperatures: rows(&run, "probes")
                .first()
                .and_then(|r| r["temperatures"].as_array().cloned())
                .map(|t| t.iter().filter_map(serde_json::Value::as_f64).collect())
                .unwrap_or_default(),
            model_layers: (config.run.algo != rewsac_common::config::Algo::Sac)
                .then_some(config.model.hidden.len()),
            finished: run.summary_path().exists(),
            build: summary["build"].as_str().map(str::to_string),
            gemm_kernel: summary["gemm_kernel"].as_str().map(str::to_string),
            order: (
                task_order.iter().position(|t| *t == config.run.task).unwrap_or(usize::MAX),
                config.run.algo as usize,
            ),
        });
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_of_another_length_than_most_is_labelled_with_it() {
        let usual = usual_length([20_000, 50_000, 20_000, 20_000].into_iter());
        assert_eq!(usual, 20_000);
        assert_eq!(length_suffix(20_000, usual), "");
        assert_eq!(length_suffix(50_000, usual), "-50k");
        assert_eq!(length_suffix(2_500, usual), "-2500");
        assert_eq!(usual_length([300, 200].into_iter()), 200, "a tie goes to the shorter");
        assert_eq!(usual_length(std::iter::empty()), 0);
    }
}
