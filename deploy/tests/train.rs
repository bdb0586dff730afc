//! `rewsac train` and `rewsac eval` as a user runs them: the run directory, determinism,
//! Ctrl-C and bit-exact resume, and bad configs refused before training starts.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn rewsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewsac")).args(args).output().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh directory path for one test's run (not created).
fn run_path(name: &str) -> PathBuf {
    let p =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn smoke(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["train", "--preset", "smoke", "--run-dir", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    rewsac(&args)
}

/// The rows of a metrics stream without the wall-clock fields, which no two runs share.
fn rows(dir: &Path, stream: &str) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join(format!("metrics/{stream}.jsonl"))).unwrap();
    text.lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            if let Some(o) = v.as_object_mut() {
                for timing in ["wall_s", "updates_per_s", "env_steps_per_s"] {
                    o.remove(timing);
                }
            }
            v
        })
        .collect()
}

fn final_policy(dir: &Path, step: u64) -> Vec<u8> {
    std::fs::read(dir.join(format!("checkpoints/policy-{step:09}.bin"))).unwrap()
}

#[test]
fn a_smoke_run_writes_the_whole_run_directory() {
    let dir = run_path("layout");
    let out = smoke(&dir, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    for file in [
        "config.toml",
        "metrics/train.jsonl",
        "metrics/episodes.jsonl",
        "metrics/eval.jsonl",
        "metrics/resources.jsonl",
        "checkpoints/latest.bin",
        "summary.json",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    assert!(dir.join("logs").is_dir());
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "algo",
        "task",
        "seed",
        "env_steps",
        "final_eval_return_mean",
        "final_eval_return_std",
        "wall_s",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}: {summary}");
    }
    assert_eq!(summary["env_steps"], 600);
    // A resources row per checkpoint (every 200 env steps of the smoke preset), each with the
    // checkpoint's size on disk and the process's peak memory.
    let resources = rows(&dir, "resources");
    let steps: Vec<u64> = resources.iter().filter_map(|r| r["env_step"].as_u64()).collect();
    assert_eq!(steps, [200, 400, 600], "{resources:?}");
    for r in &resources {
        assert!(r["checkpoint_bytes"].as_u64().is_some_and(|b| b > 1000), "{r}");
        assert!(r["peak_rss_bytes"].as_u64().is_some_and(|b| b > 1 << 20), "{r}");
    }
    // The binary says what it was built from: the workspace's version and a commit (or that
    // there was no git checkout).
    let build = summary["build"].as_str().unwrap_or_default();
    assert!(build.starts_with(env!("CARGO_PKG_VERSION")), "summary.json build: {build:?}");
    let kernel = summary["gemm_kernel"].as_str().unwrap_or_default();
    assert!(
        ["avx512", "avx2", "portable"].contains(&kernel),
        "summary.json gemm_kernel: {kernel:?}"
    );
    assert_eq!(summary["algo"], "sac");
    let train = rows(&dir, "train");
    assert_eq!(train.len(), 6, "a row every 100 of 600 steps");
    assert!(train.last().unwrap()["critic_loss"].as_f64().unwrap().is_finite());
    let eval = rows(&dir, "eval");
    assert_eq!(
        eval.iter().map(|r| r["env_step"].as_u64().unwrap()).collect::<Vec<_>>(),
        [300, 600]
    );
    assert_eq!(eval.last().unwrap()["return_mean"], summary["final_eval_return_mean"]);
    // Every evaluation checks the critics against the returns it earned (InvertedPendulum's
    // early episodes terminate, so every visited state counts).
    for row in &eval {
        let states = row["states"].as_u64().unwrap_or(0);
        assert!(states > 0, "no critic check in {row}");
        for key in ["q_mean", "return_to_go_mean"] {
            assert!(row[key].as_f64().is_some_and(f64::is_finite), "{key} in {row}");
        }
    }
    // The resolved config is complete and reloads as the same run.
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(
        config.contains("task = \"InvertedPendulum-v5\"") && config.contains("[replay]"),
        "{config}"
    );

    let eval_out = rewsac(&["eval", dir.to_str().unwrap(), "--episodes", "2"]);
    assert!(eval_out.status.success(), "{}", stderr(&eval_out));
    let text = String::from_utf8_lossy(&eval_out.stdout);
    assert_eq!(text.lines().filter(|l| l.starts_with("episode ")).count(), 2, "{text}");
    let snapshot = dir.join("checkpoints/policy-000000200.bin");
    let from_snapshot =
        rewsac(&["eval", dir.to_str().unwrap(), "--checkpoint", snapshot.to_str().unwrap()]);
    assert!(from_snapshot.status.success(), "{}", stderr(&from_snapshot));
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let (a, b, c) = (run_path("det-a"), run_path("det-b"), run_path("det-c"));
    assert!(smoke(&a, &["--seed", "5"]).status.success());
    assert!(smoke(&b, &["--seed", "5"]).status.success());
    assert!(smoke(&c, &["--seed", "6"]).status.success());
    for stream in ["train", "episodes", "eval"] {
        assert_eq!(rows(&a, stream), rows(&b, stream), "{stream} differs between equal seeds");
    }
    assert_eq!(
        final_policy(&a, 600),
        final_policy(&b, 600),
        "parameters differ between equal seeds"
    );
    assert_ne!(rows(&a, "train"), rows(&c, "train"), "another seed, another run");
    assert_ne!(final_policy(&a, 600), final_policy(&c, 600));
}

#[test]
fn evaluations_and_checkpoints_do_not_change_training() {
    // They share the learner (its workspace) and run between updates; a side effect would
    // show as a different run, which equal schedules (the determinism tests) cannot see.
    let (a, b) = (run_path("sched-a"), run_path("sched-b"));
    let often = ["--set", "eval.every=70", "--set", "checkpoint.every=90"];
    let rarely = ["--set", "eval.every=600", "--set", "checkpoint.every=600"];
    for pe in [&[][..], &["--algo", "pe-sac", "--task", "Hopper"][..]] {
        assert!(smoke(&a, &[pe, &often[..]].concat()).status.success());
        assert!(smoke(&b, &[pe, &rarely[..]].concat()).status.success());
        assert_eq!(
            rows(&a, "train"),
            rows(&b, "train"),
            "training differs with the schedule {pe:?}"
        );
        assert_eq!(final_policy(&a, 600), final_policy(&b, 600), "parameters differ {pe:?}");
        for dir in [&a, &b] {
            std::fs::remove_dir_all(dir).unwrap();
        }
    }
}

/// Starts a long smoke run in `dir` and waits for its first checkpoint.
fn start_long_run(dir: &Path) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_rewsac"))
        .args(long_run(dir))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !dir.join("checkpoints/latest.bin").exists() {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// Starts a long smoke run in `dir`, waits for its first checkpoint and a little more, then
/// sends `signal`; returns the finished process's output.
fn interrupt(dir: &Path, signal: &str) -> Output {
    let child = start_long_run(dir);
    // Somewhere inside the next checkpoint interval.
    std::thread::sleep(Duration::from_millis(150));
    let kill = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    child.wait_with_output().unwrap()
}

const LONG_STEPS: u64 = 40_000;

fn long_run(dir: &Path) -> Vec<String> {
    let steps = LONG_STEPS.to_string();
    let fixed = ["train", "--preset", "smoke", "--set", "checkpoint.every=5000"];
    let rest = ["--set", "log.train_every=1000", "--steps", &steps, "--run-dir"];
    fixed.iter().chain(&rest).map(|s| s.to_string()).chain([dir.display().to_string()]).collect()
}

/// While a run trains, a second `rewsac train` on its directory is refused and names the
/// process; once that one has stopped, `--resume` takes it over.
#[test]
fn a_run_in_progress_is_not_run_twice() {
    let dir = run_path("held");
    let mut child = start_long_run(&dir);
    let in_use = format!("is in use: process {} is running it", child.id());
    let again = rewsac(&["train", "--resume", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(1), "{}", stderr(&again));
    assert!(stderr(&again).contains(&in_use), "{}", stderr(&again));
    let fresh = smoke(&dir, &[]);
    assert_eq!(fresh.status.code(), Some(1), "{}", stderr(&fresh));
    assert!(stderr(&fresh).contains(&in_use), "{}", stderr(&fresh));
    assert!(child.try_wait().unwrap().is_none(), "the first run was disturbed");
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let resumed = rewsac(&["train", "--resume", dir.to_str().unwrap()]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert!(dir.join("summary.json").exists());
}

/// Ctrl-C at an arbitrary step writes a checkpoint and `--resume` finishes the run exactly as
/// an uninterrupted one; after a hard kill, `--resume` continues from the last periodic
/// checkpoint, rewinding the metrics written after it, to the same end.
#[test]
fn interrupted_and_killed_runs_resume_bit_exactly() {
    let (whole, cut, killed) = (run_path("whole"), run_path("cut"), run_path("killed"));
    let out = interrupt(&cut, "-INT");
    assert_eq!(out.status.code(), Some(130), "Ctrl-C exits with 130: {}", stderr(&out));
    assert!(stderr(&out).contains("--resume"), "{}", stderr(&out));
    assert!(!cut.join("summary.json").exists(), "an interrupted run has no summary");
    let out = interrupt(&killed, "-KILL");
    assert_eq!(out.status.code(), None, "SIGKILL ends the process without an exit status");

    for dir in [&cut, &killed] {
        let resumed = rewsac(&["train", "--resume", dir.to_str().unwrap()]);
        assert!(resumed.status.success(), "{}", stderr(&resumed));
    }
    let reference =
        Command::new(env!("CARGO_BIN_EXE_rewsac")).args(long_run(&whole)).output().unwrap();
    assert!(reference.status.success(), "{}", stderr(&reference));
    for dir in [&cut, &killed] {
        for stream in ["train", "episodes", "eval"] {
            assert_eq!(
                rows(dir, stream),
                rows(&whole, stream),
                "{stream} of {} differs",
                dir.display()
            );
        }
        let (a, b) = (final_policy(dir, LONG_STEPS), final_policy(&whole, LONG_STEPS));
        assert_eq!(a, b, "parameters of {} differ", dir.display());
    }
}

/// SIGKILL at 50 instants while a run writes a checkpoint every few env steps: every resume
/// finds an intact checkpoint (the previous or the new one, never a torn one) and goes on.
#[test]
fn a_kill_at_any_instant_leaves_an_intact_checkpoint() {
    let dir = run_path("kill-loop");
    let args = |resume: bool| -> Vec<String> {
        let mut a: Vec<String> = ["train", "--preset", "smoke", "--set", "checkpoint.every=10"]
            .iter()
            .chain(&["--set", "eval.every=100000", "--steps", "1000000"])
            .map(|s| s.to_string())
            .collect();
        if resume {
            a = vec!["train".into(), "--resume".into()];
        } else {
            a.push("--run-dir".into());
        }
        a.push(dir.display().to_string());
        a
    };
    let spawn = |resume: bool| {
        Command::new(env!("CARGO_BIN_EXE_rewsac"))
            .args(args(resume))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let first = spawn(false);
    let start = Instant::now();
    while !dir.join("checkpoints/latest.bin").exists() {
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut child = first;
    // A fixed sequence of instants (an LCG), so a failure can be repeated.
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    for kill in 0..50 {
        state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        std::thread::sleep(Duration::from_millis(100 + (state >> 33) % 400));
        let pid = child.id().to_string();
        assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(
            out.status.code(),
            None,
            "kill {kill}: the run ended by itself: {}",
            stderr(&out)
        );
        child = spawn(true);
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success()
    );
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "the last resume ran: {}", stderr(&out));
}

/// A run directory on a full disk (a 1 MiB tmpfs in a private mount namespace): the run stops
/// with the file it could not write and the reason, leaves no partial temporary file, and
/// resumes from its last checkpoint once there is room.
#[test]
fn a_full_disk_is_a_clear_error_and_the_run_resumes_after_it() {
    let mount = run_path("full-disk");
    std::fs::create_dir_all(&mount).unwrap();
    let exe = env!("CARGO_BIN_EXE_rewsac");
    let run = mount.join("run");
    let script = format!(
        "mount -t tmpfs -o size=1m tmpfs {m} || exit 90; \
         {exe} train --preset smoke --algo pe-sac --steps 100000 --set checkpoint.every=100 --run-dir {r} 2>&1; \
         echo \"status $?\"; ls {r}/checkpoints; \
         mount -o remount,size=64m {m}; {exe} train --resume {r} --steps 5000 2>&1; echo \"status $?\"",
        m = mount.display(),
        r = run.display()
    );
    let out = Command::new("unshare").args(["-m", "sh", "-c", &script]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.code() != Some(90), "cannot mount a tmpfs here: {text}{}", stderr(&out));
    let (first, rest) = text.split_once("status ").unwrap_or_else(|| panic!("{text}"));
    assert!(rest.starts_with('1'), "the full disk ends the run with status 1: {text}");
    assert!(
        first.contains("No space left on device") && first.contains(&run.display().to_string()),
        "{text}"
    );
    assert!(!rest.contains(".tmp"), "a partial temporary file is left: {text}");
    assert!(rest.contains("5000 env steps") && rest.trim_end().ends_with("status 0"), "{text}");
}

#[test]
fn bad_configs_fail_before_training_and_name_the_key() {
    let cases: [(&[&str], &[&str]); 14] = [
        (&["--set", "sac.lrr=1e-3"], &["sac.lrr", "keys of [sac]"]),
        (&["--set", "sac.batch_size=abc"], &["sac.batch_size", "integer"]),
        (&["--set", "sac.batch_size=-5"], &["sac.batch_size"]),
        (&["--set", "sac.gamma=1.5"], &["sac.gamma"]),
        (&["--task", "Nope"], &["Nope", "Hopper-v5"]),
        (&["--set", "nonsense"], &["key=value"]),
        (&["--threads", "3"], &["--threads", "sac.threads", "1 or 2"]),
        // Sizes the machine cannot hold: refused before anything is allocated.
        (
            &["--set", "replay.capacity=1000000000000"],
            &["needs about", "TiB", "lower `replay.capacity`"],
        ),
        (&["--set", "sac.hidden=[100000000, 100000000]"], &["needs about", "lower `sac.hidden`"]),
        (
            &["--set", "sac.batch_size=1000000000", "--set", "replay.capacity=1000000000"],
            &["lower `"],
        ),
        (&["--set", "sac.lr=nan"], &["sac.lr", "finite"]),
        (&["--set", "replay.capacity=0"], &["replay.capacity"]),
        (&["--set", "sac.hidden=\"wide\""], &["sac.hidden"]),
        (&["--config", "/dev/urandom-copy"], &["/dev/urandom-copy"]),
    ];
    // A config file of random bytes.
    let garbage: Vec<u8> =
        (0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    std::fs::write("/tmp/rewsac-garbage-config.toml", garbage).unwrap();
    let cases = cases.map(|(extra, needles)| {
        if extra == ["--config", "/dev/urandom-copy"] {
            (
                &["--config", "/tmp/rewsac-garbage-config.toml"][..],
                &["rewsac-garbage-config.toml"][..],
            )
        } else {
            (extra, needles)
        }
    });
    for (i, (extra, needles)) in cases.iter().enumerate() {
        let dir = run_path(&format!("bad{i}"));
        let out = smoke(&dir, extra);
        assert_eq!(out.status.code(), Some(1), "{extra:?} must fail: {}", stderr(&out));
        let err = stderr(&out);
        for needle in *needles {
            assert!(err.contains(needle), "{extra:?}: message lacks {needle:?}: {err}");
        }
        assert!(!dir.exists(), "{extra:?}: nothing is written before the config is valid");
        assert!(!err.contains("memory allocation of"), "{extra:?}: an allocator abort: {err}");
    }
    let preset = rewsac(&["train", "--preset", "quick"]);
    assert!(!preset.status.success() && stderr(&preset).contains("smoke"), "{}", stderr(&preset));
}

#[test]
fn broken_resumes_are_clear_errors() {
    let missing = rewsac(&["train", "--resume", "/nonexistent/run"]);
    assert!(
        !missing.status.success() && stderr(&missing).contains("/nonexistent/run"),
        "{}",
        stderr(&missing)
    );

    let dir = run_path("corrupt");
    assert!(smoke(&dir, &[]).status.success());
    let ck = dir.join("checkpoints/latest.bin");
    let mut bytes = std::fs::read(&ck).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0xFF;
    std::fs::write(&ck, bytes).unwrap();
    let out = rewsac(&["train", "--resume", dir.to_str().unwrap(), "--steps", "700"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("corrupted"), "{}", stderr(&out));
    let again = smoke(&dir, &[]);
    assert!(
        !again.status.success() && stderr(&again).contains("--resume"),
        "a run directory is never overwritten: {}",
        stderr(&again)
    );
}

/// PE-SAC writes its model metrics, repeats by seed, and continues bit-exactly from the
/// checkpoint at the end of a shorter run (ensemble, imaginary pool and all), here on two
/// threads where the first part ran on one; the longer length is kept, a shorter one refused.
#[test]
fn pe_sac_repeats_by_seed_and_resumes_bit_exactly() {
    let pe = ["--algo", "pe-sac", "--task", "Hopper"];
    let (a, b, split) = (run_path("pe-a"), run_path("pe-b"), run_path("pe-split"));
    assert!(smoke(&a, &pe).status.success());
    assert!(smoke(&b, &pe).status.success());
    let first = smoke(&split, &[&pe[..], &["--steps", "300"]].concat());
    assert!(first.status.success(), "{}", stderr(&first));
    let rest =
        rewsac(&["train", "--resume", split.to_str().unwrap(), "--steps", "600", "--threads", "2"]);
    assert!(rest.status.success(), "{}", stderr(&rest));
    // The run's config.toml records its new length, so a later --resume keeps it.
    let config: toml::Table =
        std::fs::read_to_string(split.join("config.toml")).unwrap().parse().unwrap();
    assert_eq!(config["run"]["steps"].as_integer(), Some(600));
    let shorter = rewsac(&["train", "--resume", split.to_str().unwrap(), "--steps", "500"]);
    assert_eq!(shorter.status.code(), Some(1), "{}", stderr(&shorter));
    assert!(
        stderr(&shorter).contains("run.steps = 500 is less than the 600 env steps"),
        "{}",
        stderr(&shorter)
    );
    let model = rows(&a, "model");
    assert_eq!(model.len(), 6, "a refit every 100 steps after the 100 random ones");
    assert!(model.iter().all(|r| r["holdout_mse_mean"].as_f64().is_some_and(f64::is_finite)));
    let train = rows(&a, "train");
    assert!(train.last().unwrap()["imaginary_pool_size"].as_u64().unwrap() > 0);
    for stream in ["train", "episodes", "eval", "model"] {
        assert_eq!(rows(&a, stream), rows(&b, stream), "{stream}: same seed, same run");
        assert_eq!(rows(&a, stream), rows(&split, stream), "{stream}: resumed run differs");
    }
    assert_eq!(final_policy(&a, 600), final_policy(&b, 600));
    assert_eq!(final_policy(&a, 600), final_policy(&split, 600));
}

/// ReW-PE-SAC writes its weights and probes, repeats by seed, continues bit-exactly from a
/// checkpoint (weight network, its optimiser and feature statistics included), and with
/// `reweight.learn = false` (no meta step, every weight 1) is PE-SAC exactly.
#[test]
fn rew_pe_sac_repeats_resumes_and_without_learning_is_pe_sac() {
    let rew = ["--algo", "rew-pe-sac", "--task", "Hopper"];
    let (a, b, split) = (run_path("rew-a"), run_path("rew-b"), run_path("rew-split"));
    assert!(smoke(&a, &rew).status.success());
    assert!(smoke(&b, &rew).status.success());
    let first = smoke(&split, &[&rew[..], &["--steps", "300"]].concat());
    assert!(first.status.success(), "{}", stderr(&first));
    let rest = rewsac(&["train", "--resume", split.to_str().unwrap(), "--steps", "600"]);
    assert!(rest.status.success(), "{}", stderr(&rest));
    let weights = rows(&a, "weights");
    assert_eq!(weights.len(), 501, "a row per iteration from env step 100 to 600");
    let sigma3 = 1.0 / (1.0 + (-3.0f64).exp());
    let first_median = weights[0]["weight_q50"].as_f64().unwrap();
    assert!((first_median - sigma3).abs() < 0.05, "initial weights near σ(3): {first_median}");
    for row in &weights {
        let q = ["weight_q25", "weight_q50", "weight_q75"].map(|k| row[k].as_f64().unwrap());
        assert!(0.0 < q[0] && q[0] <= q[1] && q[1] <= q[2] && q[2] < 1.0, "{row}");
        assert!(row["meta"]["objective"].as_f64().is_some_and(f64::is_finite), "{row}");
    }
    assert_eq!(rows(&a, "probes").len(), 11, "probes every 50 env steps from step 100");
    for stream in ["train", "episodes", "eval", "model", "weights", "probes"] {
        assert_eq!(rows(&a, stream), rows(&b, stream), "{stream}: same seed, same run");
        assert_eq!(rows(&a, stream), rows(&split, stream), "{stream}: resumed run differs");
    }
    assert_eq!(final_policy(&a, 600), final_policy(&b, 600));
    assert_eq!(final_policy(&a, 600), final_policy(&split, 600));
    assert_ne!(rows(&a, "train"), rows(&run_pe(), "train"), "learned weights change the run");
    let normalized = run_path("rew-normalized");
    let out =
        smoke(&normalized, &[&rew[..], &["--set", "reweight.normalize_weights=true"]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(rows(&normalized, "weights")[0], weights[0], "the first meta step is the same");
    assert_ne!(
        rows(&normalized, "train"),
        rows(&a, "train"),
        "normalised weights change the updates"
    );

    let fixed = run_path("rew-fixed");
    let out = smoke(&fixed, &[&rew[..], &["--set", "reweight.learn=false"]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let pe = run_pe();
    for stream in ["train", "episodes", "eval", "model"] {
        assert_eq!(rows(&fixed, stream), rows(&pe, stream), "{stream}: fixed weights are PE-SAC");
    }
    assert_eq!(final_policy(&fixed, 600), final_policy(&pe, 600));
    assert!(rows(&fixed, "weights").is_empty());
}

/// Two actors of two env steps an iteration (the layout a `sync` pipeline run shares): each
/// actor runs its own episodes, the run repeats by seed and resumes bit-exactly, and a
/// checkpoint refuses another actor count.
#[test]
fn several_actors_repeat_and_resume_bit_exactly() {
    let two = [
        "--algo",
        "rew-pe-sac",
        "--task",
        "InvertedPendulum-v5",
        "--set",
        "pipeline.actors=2",
        "--set",
        "pipeline.steps_per_actor=2",
    ];
    let (a, b, split) = (run_path("actors-a"), run_path("actors-b"), run_path("actors-split"));
    assert!(smoke(&a, &two).status.success());
    assert!(smoke(&b, &two).status.success());
    let first = smoke(&split, &[&two[..], &["--steps", "300"]].concat());
    assert!(first.status.success(), "{}", stderr(&first));
    // The same checkpoint under a config with three actors.
    let wrong = run_path("actors-wrong");
    std::fs::create_dir_all(wrong.join("checkpoints")).unwrap();
    let config = std::fs::read_to_string(split.join("config.toml")).unwrap();
    assert!(config.contains("actors = 2"), "{config}");
    std::fs::write(wrong.join("config.toml"), config.replace("actors = 2", "actors = 3")).unwrap();
    let latest = "checkpoints/latest.bin";
    std::fs::copy(split.join(latest), wrong.join(latest)).unwrap();
    let refused = rewsac(&["train", "--resume", wrong.to_str().unwrap()]);
    let message = stderr(&refused);
    assert!(message.contains("2 actors") && message.contains("pipeline.actors = 3"), "{message}");
    let rest = rewsac(&["train", "--resume", split.to_str().unwrap(), "--steps", "600"]);
    assert!(rest.status.success(), "{}", stderr(&rest));
    let episodes = rows(&a, "episodes");
    for actor in [0, 1] {
        let lengths: u64 = episodes
            .iter()
            .filter(|e| e["actor"] == actor)
            .map(|e| e["length"].as_u64().unwrap())
            .sum();
        assert!(
            lengths > 100 && lengths <= 300,
            "actor {actor} took {lengths} steps of 600 in finished episodes"
        );
    }
    assert_eq!(rows(&a, "train").last().unwrap()["replay_size"], 600);
    for stream in ["train", "episodes", "eval", "model", "weights", "probes"] {
        assert_eq!(rows(&a, stream), rows(&b, stream), "{stream}: same seed, same run");
        assert_eq!(rows(&a, stream), rows(&split, stream), "{stream}: resumed run differs");
    }
    assert_eq!(final_policy(&a, 600), final_policy(&b, 600));
    assert_eq!(final_policy(&a, 600), final_policy(&split, 600));
}

/// A PE-SAC smoke run on the paper's Hopper (made once per test binary).
fn run_pe() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = run_path("pe-reference");
        let out = smoke(&dir, &["--algo", "pe-sac", "--task", "Hopper"]);
        assert!(out.status.success(), "{}", stderr(&out));
        dir
    })
    .clone()
}
