//! The paper's table: a row per task, a column per algorithm.

use std::fmt::Write as _;

use super::RunResult;

/// Mean and sample standard deviation (0 for one value).
pub(crate) fn mean_std(xs: &[f64]) -> (f64, f64) {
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
pub(crate) fn distinct<'a>(items: impl Iterator<Item = &'a String>) -> Vec<&'a String> {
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
pub(crate) fn tables(results: &[RunResult]) -> (String, String) {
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
            run: format!("{label}-{task}-seed{seed}"),
            dir: format!("{label}-{task}-seed{seed}").into(),
            task: task.into(),
            algo: label.into(),
            label: label.into(),
            seed,
            final_return,
            evals: Vec::new(),
            critic_loss: Vec::new(),
            weight_quartiles: Default::default(),
            weight_by_depth: Vec::new(),
            weight_by_temperature: Vec::new(),
            temperatures: Vec::new(),
            model_layers: None,
            finished: true,
            build: None,
            gemm_kernel: None,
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
