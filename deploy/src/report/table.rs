//! The paper's table: a row per task, a column per algorithm.

use std::fmt::Write as _;

use super::RunResult;
use super::welch::welch;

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
    md.push_str(&comparisons(results));
    (md, csv)
}

/// Whether the paper's claims compare runs labelled `a` and `b` of algorithms `algo_a` and
/// `algo_b`: ReW-PE-SAC against PE-SAC and PE-SAC against SAC within one variant, and an
/// algorithm's variant against the algorithm (the model depth).
fn compared((a, algo_a): (&str, &str), (b, algo_b): (&str, &str)) -> bool {
    let variant = |label: &str, algo: &str| label.strip_prefix(algo).unwrap_or("").to_string();
    let (va, vb) = (variant(a, algo_a), variant(b, algo_b));
    let ordered = matches!((algo_a, algo_b), ("rew-pe-sac", "pe-sac") | ("pe-sac", "sac"));
    (ordered && va == vb) || (algo_a == algo_b && !va.is_empty() && vb.is_empty())
}

/// Welch's tests of the final performance between the labels [`compared`] pairs, per task;
/// empty when no pair has two seeds or more on both sides.
fn comparisons(results: &[RunResult]) -> String {
    let mut rows = String::new();
    for task in distinct(results.iter().map(|r| &r.task)) {
        let of_task: Vec<&RunResult> = results.iter().filter(|r| &r.task == task).collect();
        let labels = distinct(of_task.iter().map(|r| &r.label));
        let algo = |label: &str| of_task.iter().find(|r| r.label == label).map(|r| r.algo.clone());
        let values = |label: &str| -> Vec<f64> {
            of_task.iter().filter(|r| r.label == label).map(|r| r.final_return).collect()
        };
        for a in &labels {
            for b in &labels {
                let (Some(algo_a), Some(algo_b)) = (algo(a), algo(b)) else { continue };
                if !compared((a, &algo_a), (b, &algo_b)) {
                    continue;
                }
                let (xs, ys) = (values(a), values(b));
                if let Some(w) = welch(&xs, &ys) {
                    let (n_a, n_b) = (xs.len(), ys.len());
                    let p = match w.p < 0.001 {
                        true => "< 0.001".to_string(),
                        false => format!("{:.3}", w.p),
                    };
                    let _ = writeln!(
                        rows,
                        "| {task} | {a} vs {b} (n = {n_a}, {n_b}) | {:.1} | {:.2} | {:.1} | {p} |",
                        w.difference, w.t, w.df
                    );
                }
            }
        }
    }
    if rows.is_empty() {
        return rows;
    }
    let head = "\nWelch's t-tests of the final performance (two-sided), for the orderings the paper claims and for each variant against its algorithm:\n\n| task | comparison | difference of means | t | df | p |\n|---|---|---|---|---|---|\n";
    format!("{head}{rows}")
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
            steps: 20_000,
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
        assert!(!md.contains("Welch"), "one PE-SAC seed: no test");
    }

    #[test]
    fn a_p_value_below_a_thousandth_is_said_so() {
        let results = [(1, 100.0, 0.0), (2, 101.0, 1.0), (3, 100.5, 0.5)]
            .map(|(seed, pe, sac)| {
                [result("Ant", "pe-sac", seed, pe), result("Ant", "sac", seed, sac)]
            })
            .concat();
        let (md, _) = tables(&results);
        assert!(
            md.contains("| Ant | pe-sac vs sac (n = 3, 3) | 100.0 | 244.95 | 4.0 | < 0.001 |"),
            "{md}"
        );
    }

    #[test]
    fn the_paper_s_orderings_and_each_variant_against_its_algorithm_are_tested() {
        let mut results = Vec::new();
        for (seed, (pe, rew, sac)) in [(1, (1.0, 4.0, 0.0)), (2, (2.0, 6.0, 1.0))] {
            results.push(result("Ant", "pe-sac", seed, pe));
            results.push(result("Ant", "rew-pe-sac", seed, rew));
            results.push(result("Ant", "sac", seed, sac));
            let mut shallow = result("Ant", "pe-sac", seed, pe - 1.0);
            shallow.label = "pe-sac-model-2-layers".into();
            results.push(shallow);
        }
        let (md, _) = tables(&results);
        let rows: Vec<&str> = md.lines().filter(|l| l.contains(" vs ")).collect();
        // Spreads 0.5 (PE-SAC, SAC) and 2 (ReW-PE-SAC), two seeds each: with equal spreads
        // ν = 2 and p = 1 − t/√(2 + t²); ReW-PE-SAC's p by integrating Student's density.
        assert_eq!(
            rows,
            [
                "| Ant | pe-sac vs sac (n = 2, 2) | 1.0 | 1.41 | 2.0 | 0.293 |",
                "| Ant | rew-pe-sac vs pe-sac (n = 2, 2) | 3.5 | 3.13 | 1.5 | 0.129 |",
                "| Ant | pe-sac-model-2-layers vs pe-sac (n = 2, 2) | -1.0 | -1.41 | 2.0 | 0.293 |",
            ],
            "{md}"
        );
    }
}
