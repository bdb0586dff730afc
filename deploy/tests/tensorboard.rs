//! The TensorBoard event files of `rewsac train` and `rewsac tensorboard`, read back with the
//! `tensorboard` package's own reader (deploy/setup.sh's venv) and checked against the JSONL
//! streams: every numeric field of every row as `<stream>/<field>` at the row's env step, with
//! no duplicate or stale point after a killed or interrupted run is resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// Every stream of a single-process ReW-PE-SAC run.
const STREAMS: [&str; 7] = ["train", "episodes", "eval", "model", "weights", "probes", "resources"];

/// A ReW-PE-SAC smoke run on InvertedPendulum-v5, which writes every stream.
const REW: [&str; 8] = [
    "train",
    "--preset",
    "smoke",
    "--algo",
    "rew-pe-sac",
    "--task",
    "InvertedPendulum-v5",
    "--run-dir",
];

/// Reads the event files of a directory with TensorBoard's reader: each file's event count
/// and first event's `file_version` (`event_file_loader.EventFileLoader`), and every scalar
/// tag's (step, f32 bits) in order (`event_accumulator.EventAccumulator`, keeping all).
const READER: &str = r#"
import json, os, struct, sys
try:
    from tensorboard.backend.event_processing import event_accumulator as ea
    from tensorboard.backend.event_processing import event_file_loader
except ImportError as e:
    print(f"cannot import tensorboard: {e}", file=sys.stderr)
    sys.exit(3)
files = {}
for name in sorted(os.listdir(sys.argv[1])):
    events = list(event_file_loader.EventFileLoader(os.path.join(sys.argv[1], name)).Load())
    files[name] = [len(events), events[0].file_version if events else ""]
acc = ea.EventAccumulator(sys.argv[1], size_guidance={ea.SCALARS: 0})
acc.Reload()
bits = lambda v: struct.unpack("<I", struct.pack("<f", v))[0]
scalars = {t: [[s.step, bits(s.value)] for s in acc.Scalars(t)] for t in acc.Tags()["scalars"]}
json.dump({"files": files, "scalars": scalars}, sys.stdout)
"#;

/// Per tag, its points in order: (step, f32 bits).
type Scalars = BTreeMap<String, Vec<(i64, u32)>>;

struct Events {
    /// File name -> (events, file_version of the first).
    files: BTreeMap<String, (usize, String)>,
    scalars: Scalars,
}

fn rewsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewsac")).args(args).output().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh directory path for one test's run (not created).
fn run_path(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("tensorboard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// The venv interpreter deploy/setup.sh creates (`.cargo/config.toml` names it).
fn python() -> PathBuf {
    let path = PathBuf::from(
        option_env!("REWSAC_PARITY_PYTHON")
            .unwrap_or(concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/venv/bin/python")),
    );
    assert!(
        path.is_file(),
        "the Python venv with the tensorboard package is missing at {}: run deploy/setup.sh",
        path.display()
    );
    path
}

fn read_events(dir: &Path) -> Events {
    let python = python();
    let out = Command::new(&python)
        .args(["-c", READER])
        .arg(dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() != Some(3),
        "{} has no tensorboard package ({}): run deploy/setup.sh",
        python.display(),
        err.trim()
    );
    assert!(out.status.success(), "TensorBoard's reader failed on {}: {err}", dir.display());
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let files = (json["files"].as_object().unwrap().iter())
        .map(|(name, f)| {
            let events = f[0].as_u64().unwrap() as usize;
            (name.clone(), (events, f[1].as_str().unwrap().to_string()))
        })
        .collect();
    let scalars = (json["scalars"].as_object().unwrap().iter())
        .map(|(tag, points)| {
            let points = (points.as_array().unwrap().iter())
                .map(|p| (p[0].as_i64().unwrap(), p[1].as_u64().unwrap() as u32))
                .collect();
            (tag.clone(), points)
        })
        .collect();
    Events { files, scalars }
}

/// The numeric leaves of `value` as `<prefix>/<key>/<index>...` and f32.
fn flatten(prefix: &str, value: &Value, out: &mut Vec<(String, f32)>) {
    match value {
        Value::Number(n) => {
            let v = match (n.as_u64(), n.as_i64()) {
                (Some(u), _) => u as f32,
                (None, Some(i)) => i as f32,
                _ => n.as_f64().unwrap() as f32,
            };
            out.push((prefix.to_string(), v));
        }
        Value::Object(map) => {
            map.iter().for_each(|(k, v)| flatten(&format!("{prefix}/{k}"), v, out))
        }
        Value::Array(items) => {
            items.iter().enumerate().for_each(|(i, v)| flatten(&format!("{prefix}/{i}"), v, out))
        }
        Value::Null | Value::Bool(_) | Value::String(_) => {}
    }
}

/// What the event files should hold: every stream's JSONL rows, flattened; and the row count.
fn expected(run: &Path, streams: &[&str]) -> (Scalars, usize) {
    let (mut scalars, mut rows) = (Scalars::new(), 0);
    for stream in streams {
        let path = run.join(format!("metrics/{stream}.jsonl"));
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines() {
            let row: Value = serde_json::from_str(line).unwrap();
            let step = row["env_step"].as_i64().unwrap();
            let mut values = Vec::new();
            flatten(stream, &row, &mut values);
            for (tag, v) in values {
                scalars.entry(tag).or_default().push((step, v.to_bits()));
            }
            rows += 1;
        }
        assert!(!text.is_empty(), "{} is empty: the run should write it", path.display());
    }
    (scalars, rows)
}

/// The event files of `run` hold exactly its JSONL streams: one file, of the process `pid`
/// if given, version `brain.Event:2`, an event per row; every tag with every step and value.
fn assert_events_match(run: &Path, pid: Option<u32>) -> Events {
    let events = read_events(&run.join("tensorboard"));
    let (want, rows) = expected(run, &STREAMS);
    assert_eq!(events.files.len(), 1, "one event file per process: {:?}", events.files.keys());
    let (name, (count, version)) = events.files.iter().next().unwrap();
    let parts: Vec<&str> = name.split('.').collect();
    assert!(
        name.starts_with("events.out.tfevents.")
            && parts[3].parse::<u64>().is_ok()
            && parts[parts.len() - 2].parse::<u32>().is_ok()
            && name.ends_with(".train"),
        "events.out.tfevents.<seconds>.<host>.<pid>.train: {name}"
    );
    if let Some(pid) = pid {
        assert!(name.ends_with(&format!(".{pid}.train")), "the last segment's file: {name}");
    }
    assert_eq!(version, "brain.Event:2", "{name}");
    assert_eq!(*count, rows + 1, "{name}: the version event and one per JSONL row");
    let (have, need): (Vec<&String>, Vec<&String>) =
        (events.scalars.keys().collect(), want.keys().collect());
    let extra: Vec<_> = have.iter().filter(|t| !want.contains_key(**t)).collect();
    let missing: Vec<_> = need.iter().filter(|t| !events.scalars.contains_key(**t)).collect();
    assert!(
        extra.is_empty() && missing.is_empty(),
        "tags not in the JSONL: {extra:?}; tags missing: {missing:?}"
    );
    for (tag, points) in &want {
        let got = &events.scalars[tag];
        if let Some(i) = (0..points.len().max(got.len())).find(|&i| points.get(i) != got.get(i)) {
            let show = |p: Option<&(i64, u32)>| p.map(|&(s, b)| (s, f32::from_bits(b)));
            panic!(
                "{tag}: point {i} is (step, value) {:?} in TensorBoard but {:?} in the JSONL ({} points against {})",
                show(got.get(i)),
                show(points.get(i)),
                got.len(),
                points.len()
            );
        }
    }
    events
}

#[test]
fn a_smoke_run_is_in_tensorboard_and_rewritten_from_its_metrics() {
    let dir = run_path("smoke");
    let out = rewsac(&[&REW[..], &[dir.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let events = assert_events_match(&dir, None);
    for tag in [
        "train/critic_loss",
        "train/alpha",
        "episodes/return",
        "eval/return_mean",
        "eval/returns/0",
        "model/holdout_mse/0",
        "weights/weight_q50",
        "weights/meta/grad_norm",
        "weights/median_weight_by_depth/0",
        "probes/median_weight/0",
        "resources/rss_bytes",
    ] {
        assert!(events.scalars.get(tag).is_some_and(|p| !p.is_empty()), "no {tag}");
    }
    let weights = &events.scalars["weights/meta/grad_norm"];
    assert_eq!(weights.len(), 501, "a weights row per iteration from env step 100 to 600");
    assert_eq!((weights[0].0, weights[500].0), (100, 600));

    // A run made before event files existed, in an experiment's directory: the subcommand
    // writes them; run again, it replaces them.
    std::fs::remove_dir_all(dir.join("tensorboard")).unwrap();
    let named = rewsac(&["tensorboard", dir.to_str().unwrap()]);
    assert!(named.status.success(), "{}", stderr(&named));
    assert_events_match(&dir, None);
    let experiment = run_path("experiment");
    std::fs::create_dir_all(&experiment).unwrap();
    let moved = experiment.join("rew-pe-sac-InvertedPendulum-v5-seed1");
    std::fs::rename(&dir, &moved).unwrap();
    let again = rewsac(&["tensorboard", experiment.to_str().unwrap()]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(stderr(&again).contains("replacing 1 old file"), "{}", stderr(&again));
    assert_events_match(&moved, None);
    let nothing = rewsac(&["tensorboard", experiment.to_str().unwrap(), "/nonexistent/runs"]);
    assert!(!nothing.status.success(), "{}", stderr(&nothing));
    assert!(stderr(&nothing).contains("cannot read /nonexistent/runs"), "{}", stderr(&nothing));
    std::fs::remove_dir_all(&moved).unwrap();
    let empty = rewsac(&["tensorboard", experiment.to_str().unwrap()]);
    assert!(stderr(&empty).contains("holds no run directory"), "{}", stderr(&empty));
    std::fs::remove_dir_all(&experiment).unwrap();
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_rewsac"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < Duration::from_secs(120), "{what} did not appear");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, signal: &str) {
    let kill = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
}

/// Killed after a checkpoint (its event file then holds points that the resumed run rewinds),
/// resumed and interrupted with Ctrl-C, then resumed to the end: the event files hold each
/// tag's points once, at strictly increasing steps, exactly as the JSONL.
#[test]
fn resumed_runs_have_no_duplicate_or_stale_points() {
    let dir = run_path("resumed");
    let run = dir.to_str().unwrap();
    let long = ["--steps", "6000", "--set", "checkpoint.every=1000"];
    let first = spawn(&[&REW[..], &[run], &long[..]].concat());
    wait_for("the first checkpoint", || dir.join("checkpoints/latest.bin").exists());
    std::thread::sleep(Duration::from_millis(300));
    signal(&first, "-KILL");
    let out = first.wait_with_output().unwrap();
    assert_eq!(out.status.code(), None, "SIGKILL: {}", stderr(&out));

    let second = spawn(&["train", "--resume", run]);
    let pid = second.id();
    let tensorboard = dir.join("tensorboard");
    wait_for("the resumed run's event file", || {
        std::fs::read_dir(&tensorboard)
            .into_iter()
            .flatten()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(&format!(".{pid}.train")))
    });
    std::thread::sleep(Duration::from_millis(500));
    signal(&second, "-INT");
    let out = second.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "Ctrl-C: {}", stderr(&out));

    let last = spawn(&["train", "--resume", run]);
    let pid = last.id();
    let out = last.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let events = assert_events_match(&dir, Some(pid));
    for (tag, points) in &events.scalars {
        if let Some(w) = points.windows(2).find(|w| w[0].0 >= w[1].0) {
            panic!("{tag}: step {} follows step {}", w[1].0, w[0].0);
        }
    }
    assert_eq!(events.scalars["train/env_step"].last().map(|p| p.0), Some(6000));
    std::fs::remove_dir_all(&dir).unwrap();
}
