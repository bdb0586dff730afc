//! `rewsac cost` as a user runs it: a row per algorithm and replay size, the prediction per
//! algorithm, the epochs' source named, and sizes it cannot measure refused before anything runs.

use std::path::Path;
use std::process::{Command, Output};

fn rewsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewsac")).args(args).output().unwrap()
}

#[test]
fn the_cost_table_has_every_algorithm_and_size_and_a_prediction() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cost-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let dir = out.to_str().unwrap();
    let sizes = "--sizes=300,600";
    let predict = "--predict-steps=1000,200000";
    let run =
        rewsac(&["cost", "--preset", "smoke", sizes, "--iterations", "3", predict, "--out", dir]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let table = std::fs::read_to_string(out.join("cost.md")).unwrap();
    assert_eq!(String::from_utf8_lossy(&run.stdout), table, "the table is printed as written");
    for algo in ["sac", "pe-sac", "rew-pe-sac"] {
        for size in [300, 600] {
            let row = format!("| {algo} | {size} | ");
            assert!(table.lines().any(|l| l.starts_with(&row)), "no row {row:?}: {table}");
        }
        // One prediction per run length asked for, the longer one costing no less (in hours to
        // two decimals, which a smoke-sized run can leave equal).
        let hours = |steps: u64| -> f64 {
            let row = format!("| {algo} | {steps} | ");
            let line = table.lines().find(|l| l.starts_with(&row) && l.ends_with(" h |"));
            let cell =
                line.and_then(|l| l.split('|').nth(3)).map(|c| c.trim().trim_end_matches(" h"));
            cell.and_then(|c| c.parse().ok()).unwrap_or_else(|| panic!("no {row:?}: {table}"))
        };
        assert!(hours(1000) <= hours(200_000), "{table}");
    }
    assert!(table.contains("predictions for 1000, 200000 env steps"), "{table}");
    assert!(table.contains("GEMM kernel, 0.1.0 "), "the machine and build are named: {table}");
    assert!(table.contains("assumed 150 for the first fit and 15 a refit"), "{table}");
    // The scratch runs are removed.
    let left: Vec<_> = std::fs::read_dir(&out).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(left, ["cost.md"], "{left:?}");

    let refused = rewsac(&["cost", "--preset", "smoke", "--sizes=50", "--out", dir]);
    assert_eq!(refused.status.code(), Some(1));
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(message.contains("50 is not above sac.random_steps = 100"), "{message}");
    std::fs::remove_dir_all(&out).unwrap();
}
