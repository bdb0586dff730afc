//! A run as the tests drive it: `rewsac` commands on a run directory, its metrics, and the
//! processes and shared memory it leaves (or must not leave) on the machine.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::{bin, stderr};

/// `root/name`, emptied.
pub fn fresh_dir(root: &Path, name: &str) -> PathBuf {
    let p = root.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// `rewsac <args> --run-dir DIR`, smoke preset.
pub fn rewsac(command: &str, dir: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin("rewsac"));
    c.args([command, "--preset", "smoke", "--run-dir"]).arg(dir).args(extra);
    c
}

/// Runs `c` to its end.
pub fn output(mut c: Command) -> Output {
    c.output().unwrap()
}

/// The rows of a metrics stream without the wall-clock fields.
pub fn rows(dir: &Path, stream: &str) -> Vec<Value> {
    let text =
        std::fs::read_to_string(dir.join(format!("metrics/{stream}.jsonl"))).unwrap_or_default();
    text.lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            for timing in ["wall_s", "updates_per_s", "env_steps_per_s"] {
                v.as_object_mut().map(|o| o.remove(timing));
            }
            v
        })
        .collect()
}

pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The processes whose command line names `dir`: pid and command line.
pub fn processes_of(dir: &Path) -> Vec<(String, String)> {
    let needle = dir.to_string_lossy().into_owned();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(&needle) {
            found.push((entry.file_name().to_string_lossy().into_owned(), cmdline));
        }
    }
    found
}

/// The shared-memory and iceoryx2 files of run `run_id` (node directories included).
pub fn shm_of(run_id: &str) -> Vec<PathBuf> {
    rewsac_common::pipeline::cleanup::leftovers(run_id)
}

/// Waits until `dir`'s learner has logged a train row, or panics.
pub fn wait_for_training(dir: &Path, launch: &mut Child) {
    let start = Instant::now();
    while rows(dir, "train").is_empty() {
        assert!(launch.try_wait().unwrap().is_none(), "the launch ended before training");
        assert!(start.elapsed() < Duration::from_secs(120), "no train row appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A long launch of `algo` on Hopper with two actors, once it is training; and its run id.
pub fn launch_training(dir: &Path, algo: &str) -> (Child, String) {
    let args = ["--algo", algo, "--task", "Hopper", "--actors", "2", "--steps", "100000"];
    let mut c = rewsac("launch", dir, &args);
    let mut launch = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let run_id = format!("{}-{}", dir.file_name().unwrap().to_string_lossy(), launch.id());
    wait_for_training(dir, &mut launch);
    (launch, run_id)
}

/// Checks that nothing of the run in `dir` is left: no process, no shared memory.
pub fn assert_nothing_left(dir: &Path, run_id: &str) {
    assert_eq!(processes_of(dir), Vec::new(), "processes of the run remain");
    assert_eq!(shm_of(run_id), Vec::<PathBuf>::new(), "shared memory of the run remains");
}

/// `rewsac launch --resume dir` until its supervisor writes a status row again (it then
/// handles SIGTERM), then SIGTERM: it must stop with 130 and leave nothing. Its stderr.
pub fn resume_and_stop(dir: &Path) -> String {
    let mut resumed = Command::new(bin("rewsac"))
        .args(["launch", "--resume"])
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_id = format!("{}-{}", dir.file_name().unwrap().to_string_lossy(), resumed.id());
    let status_rows = || {
        let text = std::fs::read_to_string(dir.join("metrics/pipeline.jsonl")).unwrap_or_default();
        text.lines().count()
    };
    let before = status_rows();
    let start = Instant::now();
    while status_rows() <= before {
        if resumed.try_wait().unwrap().is_some() {
            panic!("the resume ended early: {}", stderr(&resumed.wait_with_output().unwrap()));
        }
        assert!(start.elapsed() < Duration::from_secs(60), "the resumed run wrote no status row");
        std::thread::sleep(Duration::from_millis(50));
    }
    let message = interrupt(resumed);
    assert_nothing_left(dir, &run_id);
    message
}

/// SIGTERM to `launch` (a supervisor, as Ctrl-C would): it must stop with 130, interrupted.
/// Its stderr.
pub fn interrupt(launch: Child) -> String {
    let pid = launch.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let out = launch.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{message}");
    message
}
