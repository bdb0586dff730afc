//! `rewsac launch` as a user runs it: every process kind on real MuJoCo tasks and real
//! iceoryx2 shared memory. A `sync` run is the single-process run bit for bit; an interrupted
//! run resumes to the same end; bad configs start nothing; two runs side by side do not meet.
//! The faults are in `faults.rs`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rewsac_common::ipc::Channel;
use rewsac_tests::run::*;
use rewsac_tests::{bin, stderr};

fn run_path(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    fresh_dir(root, &format!("pipeline-{name}-{}", std::process::id()))
}

const REW: [&str; 6] = ["--algo", "rew-pe-sac", "--task", "InvertedPendulum-v5", "--seed", "3"];

/// Two pipeline runs side by side and the single-process run of the same config: all three
/// end with the same parameters (policy, critics, weight network, ensemble) and write the same
/// metrics.
#[test]
fn sync_runs_match_the_trainer_bit_for_bit_and_side_by_side_runs_do_not_meet() {
    let (a, b, single) = (run_path("sync-a"), run_path("sync-b"), run_path("single"));
    let launch = |dir: &Path| {
        let mut c = rewsac("launch", dir, &REW);
        c.args(["--actors", "2"]).stdout(Stdio::piped()).stderr(Stdio::piped());
        c.spawn().unwrap()
    };
    let (run_a, run_b) = (launch(&a), launch(&b));
    let trained =
        output(rewsac("train", &single, &[&REW[..], &["--set", "pipeline.actors=2"]].concat()));
    assert!(trained.status.success(), "{}", stderr(&trained));
    for (dir, child) in [(&a, run_a), (&b, run_b)] {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}: {}", dir.display(), stderr(&out));
        let s = summary(dir);
        let checksums = &s["checksums"];
        for part in ["policy", "critic", "weights", "ensemble"] {
            assert!(checksums[part].is_string(), "{part} missing in {s}");
        }
        assert_eq!(
            checksums,
            &summary(&single)["checksums"],
            "{}: parameters differ",
            dir.display()
        );
        for stream in ["train", "episodes", "eval", "model", "weights", "probes"] {
            assert_eq!(rows(dir, stream), rows(&single, stream), "{stream} of {}", dir.display());
        }
    }
    assert!(!rows(&single, "episodes").is_empty() && !rows(&single, "probes").is_empty());
}

/// SAC (actors and learner only) and PE-SAC (with the model-trainer) in `sync` mode are the
/// single-process runs too.
#[test]
fn sac_and_pe_sac_pipelines_match_the_trainer() {
    for algo in ["sac", "pe-sac"] {
        let (launched, single) =
            (run_path(&format!("{algo}-launch")), run_path(&format!("{algo}-single")));
        let args = ["--algo", algo, "--task", "InvertedPendulum-v5"];
        let out = output(rewsac("launch", &launched, &[&args[..], &["--actors", "2"]].concat()));
        assert!(out.status.success(), "{algo}: {}", stderr(&out));
        let out = output(rewsac(
            "train",
            &single,
            &[&args[..], &["--set", "pipeline.actors=2"]].concat(),
        ));
        assert!(out.status.success(), "{algo}: {}", stderr(&out));
        assert_eq!(summary(&launched)["checksums"], summary(&single)["checksums"], "{algo}");
        for stream in ["train", "episodes", "eval", "model"] {
            assert_eq!(rows(&launched, stream), rows(&single, stream), "{algo}: {stream}");
        }
    }
}

/// The whole pipeline, every process kind and two actors: metrics files well-formed, losses
/// finite, the pipeline stream records every process, each process logs to its own file.
#[test]
fn the_pipeline_runs_end_to_end_and_writes_a_whole_run_directory() {
    let dir = run_path("e2e");
    let out = output(rewsac(
        "launch",
        &dir,
        &["--algo", "rew-pe-sac", "--task", "Hopper", "--actors", "2"],
    ));
    assert!(out.status.success(), "{}", stderr(&out));
    let train = rows(&dir, "train");
    assert_eq!(train.last().unwrap()["env_step"], 600);
    for row in &train[1..] {
        for key in ["critic_loss", "actor_loss", "alpha", "q_mean"] {
            assert!(row[key].as_f64().is_some_and(f64::is_finite), "{key} in {row}");
        }
    }
    assert_eq!(rows(&dir, "model").len(), 6);
    assert_eq!(rows(&dir, "weights").len(), 251, "a weights row per learning iteration");
    assert!(
        rows(&dir, "eval").iter().all(|r| r["return_mean"].as_f64().is_some_and(f64::is_finite))
    );
    let pipeline = rows(&dir, "pipeline");
    let last = pipeline.last().expect("a pipeline row at the end");
    let names: Vec<&str> = last["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["process"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["actor-0", "actor-1", "model-trainer", "weight-meta", "learner"]);
    for name in &names {
        let log = std::fs::read_to_string(dir.join(format!("logs/{name}.log"))).unwrap();
        assert!(log.contains(&format!("{name} joined")), "{name}: {log}");
    }
    let s = summary(&dir);
    assert_eq!((s["algo"].as_str(), s["env_steps"].as_u64()), (Some("rew-pe-sac"), Some(600)));
}

/// The runs the resume tests stop and resume: a checkpoint part every 100 iterations of 2 actors.
const RESUMED_RUN: [&str; 8] = [
    "--algo",
    "rew-pe-sac",
    "--task",
    "Hopper",
    "--steps",
    "1200",
    "--set",
    "checkpoint.every=200",
];

/// Launches a run with `args` (its `checkpoint.every` 200 env steps, 2 actors) and stops it
/// with SIGTERM once each of `processes` has written its part of iteration 99.
fn interrupt_after_first_part(dir: &Path, args: &[&str], processes: &[&str]) {
    let mut c = rewsac("launch", dir, args);
    let mut launch = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let start = Instant::now();
    let part = |p: &&str| dir.join(format!("checkpoints/parts/{p}-000000099.bin")).exists();
    while !processes.iter().all(part) {
        assert!(
            launch.try_wait().unwrap().is_none(),
            "the launch ended before its first checkpoint"
        );
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint part appeared");
        std::thread::sleep(Duration::from_millis(10));
    }
    let message = interrupt(launch);
    assert!(message.contains("rewsac launch --resume"), "{message}");
}

/// `rewsac launch --resume dir`.
fn resume(dir: &Path) -> Command {
    let mut c = Command::new(bin("rewsac"));
    c.args(["launch", "--resume"]).arg(dir);
    c
}

/// Stopped mid-run (SIGTERM), a `sync` run continues with `rewsac launch --resume` from the
/// newest iteration every process checkpointed, to the same parameters and metrics as the
/// single-process run.
#[test]
fn an_interrupted_run_resumes_to_the_same_end() {
    let (dir, single) = (run_path("resumed"), run_path("resumed-single"));
    let args = RESUMED_RUN;
    interrupt_after_first_part(&dir, &[&args[..], &["--actors", "2"]].concat(), &["learner"]);
    let out = output(resume(&dir));
    assert!(out.status.success(), "{}", stderr(&out));
    let out =
        output(rewsac("train", &single, &[&args[..], &["--set", "pipeline.actors=2"]].concat()));
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(summary(&dir)["checksums"], summary(&single)["checksums"]);
    for stream in ["train", "eval", "model", "weights", "probes"] {
        assert_eq!(rows(&dir, stream), rows(&single, stream), "{stream}");
    }
}

/// `async` mode with `max_staleness = 2`: the run completes, no process but the actors (which
/// never wait for a snapshot) uses one more than 2 iterations old, and the losses stay finite.
/// An actor runs ahead of the learner by its `real` buffer at most, so its policy is at most
/// one iteration older than that.
#[test]
fn async_runs_use_no_input_staler_than_allowed() {
    let dir = run_path("async");
    let args = [
        "--algo",
        "rew-pe-sac",
        "--task",
        "Hopper",
        "--actors",
        "2",
        "--mode",
        "async",
        "--max-staleness",
        "2",
    ];
    let out = output(rewsac("launch", &dir, &args));
    assert!(out.status.success(), "{}", stderr(&out));
    let last = rows(&dir, "pipeline").pop().expect("a pipeline row");
    let actor_bound = Channel::Real.qos(2, 2).buffer as u64 + 1;
    for p in last["processes"].as_array().unwrap() {
        let (name, staleness) =
            (p["process"].as_str().unwrap(), p["max_staleness"].as_u64().unwrap());
        let bound = if name.starts_with("actor") { actor_bound } else { 2 };
        assert!(staleness <= bound, "{name} used a snapshot {staleness} iterations old");
    }
    for row in &rows(&dir, "train")[1..] {
        assert!(row["critic_loss"].as_f64().is_some_and(f64::is_finite), "{row}");
    }
    assert_eq!(summary(&dir)["env_steps"], 600);
}

/// A bad config or mode is refused before anything starts.
#[test]
fn bad_configs_start_nothing() {
    let cases: [(&[&str], &str); 7] = [
        (&["--set", "sac.lr=-1"], "`sac.lr` = -1"),
        (&["--set", "pipeline.deadline_s=0"], "`pipeline.deadline_s` = 0"),
        (&["--actors", "0"], "`pipeline.actors` = 0"),
        (&["--mode", "sync", "--max-staleness", "2"], "0 in `sync` mode"),
        // Sizes the machine cannot hold, in memory and in /dev/shm.
        (&["--set", "replay.capacity=1000000000000"], "lower `replay.capacity`"),
        (&["--mode", "async", "--max-staleness", "1000000"], "or `pipeline.max_staleness`"),
        (&["--set", "pipeline.steps_per_actor=100000000"], "real/0"),
    ];
    for (i, (args, expected)) in cases.into_iter().enumerate() {
        let dir = run_path(&format!("bad-{i}"));
        let out = output(rewsac("launch", &dir, args));
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(stderr(&out).contains(expected), "{args:?}: {}", stderr(&out));
        assert!(!dir.exists(), "{args:?}: a run directory was made");
    }
}

/// Stopped mid-run (SIGTERM) after every process wrote its first part, an `async` run
/// continues with `rewsac launch --resume` from that iteration to its end: the learner's
/// metrics go on from the iteration resumed, once each, and the losses stay finite.
#[test]
fn an_interrupted_async_run_resumes_to_its_end() {
    let dir = run_path("resumed-async");
    let args = ["--actors", "2", "--mode", "async", "--max-staleness", "2"];
    let everyone = ["actor-0", "actor-1", "model-trainer", "weight-meta", "learner"];
    interrupt_after_first_part(&dir, &[&RESUMED_RUN[..], &args].concat(), &everyone);
    let out = output(resume(&dir));
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("resuming"), "{}", stderr(&out));
    let steps: Vec<u64> =
        rows(&dir, "train").iter().map(|r| r["env_step"].as_u64().unwrap()).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "train rows repeat or go back: {steps:?}");
    assert_eq!(steps.last(), Some(&1200));
    for row in rows(&dir, "train").iter().filter(|r| r["updates"].as_u64() > Some(0)) {
        assert!(row["critic_loss"].as_f64().is_some_and(f64::is_finite), "{row}");
    }
    assert_eq!(summary(&dir)["env_steps"], 1200);
}

/// The main job's script as a newcomer runs it: `--help` lists the flags, and a smoke-budget
/// launch through it takes its defaults, prints status lines with an ETA in seconds when its
/// output is not a terminal, and stops every process cleanly on Ctrl-C.
#[test]
fn the_main_job_script_launches_with_its_defaults_and_an_eta() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/launch.sh");
    bin("rewsac"); // the debug build the script runs with REWSAC_PROFILE=dev
    let help = Command::new(&script).arg("--help").env("REWSAC_PROFILE", "dev").output().unwrap();
    assert!(help.status.success(), "{}", stderr(&help));
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("--resume") && text.contains("--actors"), "{text}");

    let dir = run_path("main-job");
    let log = dir.with_extension("log");
    let child = Command::new(&script)
        .env("REWSAC_PROFILE", "dev")
        .args(["--preset", "smoke", "--steps", "1000000", "--run-dir"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let with_eta = |text: &str| {
        text.lines()
            .find(|l| {
                l.starts_with("step ")
                    && l.split("ETA ")
                        .nth(1)
                        .and_then(|r| r.split(' ').next())
                        .is_some_and(|n| n.parse::<u64>().is_ok())
            })
            .map(str::to_string)
    };
    let start = Instant::now();
    let line = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if let Some(line) = with_eta(&text) {
            break line;
        }
        assert!(start.elapsed() < Duration::from_secs(300), "no status line with an ETA:\n{text}");
        std::thread::sleep(Duration::from_millis(250));
    };
    assert!(line.contains("/1000000") && line.contains(" s  staleness"), "{line}");
    // deploy/launch.sh execs rewsac launch, so the script's process is the supervisor.
    assert!(
        Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success()
    );
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", std::fs::read_to_string(&log).unwrap());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("rewsac launch: rew-pe-sac on HalfCheetah, seed 1"),
        "the defaults: {text}"
    );
    assert!(processes_of(&dir).is_empty(), "processes left behind: {:?}", processes_of(&dir));
    // A pipeline run keeps its state in parts; `rewsac eval` takes its newest policy snapshot.
    let eval = Command::new(bin("rewsac"))
        .arg("eval")
        .arg(&dir)
        .args(["--episodes", "1"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&eval.stdout).into_owned();
    assert!(
        eval.status.success() && said.contains("checkpoints/policy-"),
        "{said}{}",
        stderr(&eval)
    );
}
