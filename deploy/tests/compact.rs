//! `rewsac compact` on a real smoke run: the weight stream keeps exactly the rows of every N-th
//! env step and its first and last, byte for byte; the record says what was thinned; a repeat
//! changes nothing, a multiple thins further, anything else is refused with the fix, and an
//! unfinished run is left whole.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn rewsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewsac")).args(args).output().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn run_path(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("compact-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// A ReW-PE-SAC smoke run, which writes a weights row every learning step.
fn smoke_rew(dir: &Path) -> Output {
    rewsac(&[
        "train",
        "--preset",
        "smoke",
        "--algo",
        "rew-pe-sac",
        "--run-dir",
        dir.to_str().unwrap(),
    ])
}

fn compact(dir: &Path, every: &str) -> Output {
    rewsac(&["compact", "--every", every, dir.to_str().unwrap()])
}

fn weights(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("metrics/weights.jsonl")).unwrap()
}

/// The lines of `full` that compaction to every `every`-th env step keeps.
fn expected(full: &str, every: u64) -> Vec<String> {
    let lines: Vec<&str> = full.lines().collect();
    let step = |l: &str| serde_json::from_str::<Value>(l).unwrap()["env_step"].as_u64().unwrap();
    (lines.iter().enumerate())
        .filter(|&(i, l)| i == 0 || i + 1 == lines.len() || step(l).is_multiple_of(every))
        .map(|(_, l)| l.to_string())
        .collect()
}

fn record(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("metrics/compacted.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn a_finished_runs_weight_stream_is_thinned_to_every_nth_step() {
    let parent = run_path("grid");
    let dir = parent.join("rew-pe-sac-smoke");
    let out = smoke_rew(&dir);
    assert!(out.status.success(), "{}", stderr(&out));
    let full = weights(&dir);
    let rows = full.lines().count();
    assert!(rows > 100, "a smoke ReW-PE-SAC run has a weights row per learning step: {rows}");
    let others: Vec<(String, String)> = ["train", "episodes", "eval", "model"]
        .iter()
        .map(|s| {
            (
                s.to_string(),
                std::fs::read_to_string(dir.join(format!("metrics/{s}.jsonl"))).unwrap(),
            )
        })
        .collect();

    // Found below the directory named, as for an experiment's --out.
    let out = compact(&parent, "7");
    assert!(out.status.success(), "{}", stderr(&out));
    let kept: Vec<String> = weights(&dir).lines().map(str::to_string).collect();
    assert_eq!(kept, expected(&full, 7));
    assert!(kept.len() < rows / 5, "{} of {rows} rows kept", kept.len());
    let r = &record(&dir)["weights"];
    assert_eq!((r["every"].as_u64(), r["rows"].as_u64()), (Some(7), Some(rows as u64)), "{r}");
    assert_eq!(r["kept"].as_u64(), Some(kept.len() as u64), "{r}");
    for (stream, text) in &others {
        let now = std::fs::read_to_string(dir.join(format!("metrics/{stream}.jsonl"))).unwrap();
        assert_eq!(&now, text, "{stream} is kept whole");
    }

    let again = compact(&dir, "7");
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(weights(&dir).lines().collect::<Vec<_>>(), kept, "a repeat changes nothing");

    let further = compact(&dir, "14");
    assert!(further.status.success(), "{}", stderr(&further));
    assert_eq!(weights(&dir).lines().map(str::to_string).collect::<Vec<_>>(), expected(&full, 14));
    let r = &record(&dir)["weights"];
    assert_eq!((r["every"].as_u64(), r["rows"].as_u64()), (Some(14), Some(rows as u64)), "{r}");

    let finer = compact(&dir, "10");
    assert!(!finer.status.success(), "rows already dropped cannot be restored");
    assert!(stderr(&finer).contains("use a multiple of 14"), "{}", stderr(&finer));

    let one = compact(&dir, "1");
    assert!(!one.status.success() && stderr(&one).contains("--every"), "{}", stderr(&one));
}

#[test]
fn an_unfinished_run_and_a_folder_without_runs_are_left_alone() {
    let dir = run_path("unfinished");
    let out = smoke_rew(&dir);
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let full = weights(&dir);
    let out = compact(&dir, "10");
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("not finished"), "{}", stderr(&out));
    assert_eq!(weights(&dir), full);
    assert!(!dir.join("metrics/compacted.json").exists());

    let empty = run_path("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = compact(&empty, "10");
    assert!(
        !out.status.success() && stderr(&out).contains("holds no run directory"),
        "{}",
        stderr(&out)
    );
}
