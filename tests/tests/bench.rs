//! `rewsac bench` as a user runs it: a row per algorithm and runner, with the rates of its
//! learning windows; a bad runner is refused before anything runs.

use std::path::Path;
use std::process::Command;

use rewsac_tests::{bin, stderr};

#[test]
fn bench_writes_a_row_per_algorithm_and_runner() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(bin("rewsac"))
        .args(["bench", "--preset", "smoke", "--task", "Hopper", "--algos", "sac,rew-pe-sac"])
        .args(["--runners", "train,async", "--iterations", "100", "--windows", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", stderr(&run));
    let table = std::fs::read_to_string(out.join("bench.md")).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .filter(|l| l.starts_with("| sac") || l.starts_with("| rew-pe-sac"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    let names: Vec<(&str, &str)> = rows.iter().map(|r| (r[1], r[2])).collect();
    assert_eq!(
        names,
        [("sac", "train"), ("sac", "async"), ("rew-pe-sac", "train"), ("rew-pe-sac", "async")]
    );
    for row in &rows {
        let median = |cell: &str| cell.split(" / ").nth(1).unwrap().parse::<f64>().unwrap();
        assert!(median(row[3]) > 0.0 && median(row[4]) > 0.0, "{row:?}");
        // Only ReW-PE-SAC takes meta steps.
        assert_eq!(median(row[5]) > 0.0, row[1] == "rew-pe-sac", "{row:?}");
    }
}

#[test]
fn an_unknown_runner_is_refused() {
    let run =
        Command::new(bin("rewsac")).args(["bench", "--runners", "train,fast"]).output().unwrap();
    assert!(!run.status.success());
    assert!(stderr(&run).contains("unknown runner `fast`"), "{}", stderr(&run));
}
