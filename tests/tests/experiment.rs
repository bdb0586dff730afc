//! `rewsac experiment` and `rewsac report` as a user runs them: the shipped smoke grid runs end
//! to end, a second call redoes nothing, its table is the runs' own numbers and its figures
//! decode, an interrupted experiment resumes its interrupted run and keeps its finished
//! ones (also when the signal went to the run, not the experiment), and a rebuild beside a
//! running grid does not stop it.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use rewsac_tests::{bin, stderr};
use serde_json::Value;

fn out_dir(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("experiment-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn experiment(file: &Path, out: &Path) -> Command {
    let mut c = Command::new(bin("rewsac"));
    c.arg("experiment").arg(file).arg("--out").arg(out);
    c
}

fn summary(run: &Path) -> Value {
    let text = std::fs::read_to_string(run.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

/// How many times the experiment started `run` (each start opens its log with a `==` line).
fn starts(out: &Path, run: &str) -> Vec<String> {
    let log = std::fs::read_to_string(out.join(format!("logs/{run}.log"))).unwrap();
    log.lines().filter(|l| l.starts_with("== rewsac")).map(str::to_string).collect()
}

#[test]
fn the_smoke_grid_runs_end_to_end_and_a_second_call_redoes_nothing() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/experiments/smoke.toml");
    let out = out_dir("smoke");
    let first = experiment(&file, &out).output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    let mut runs = Vec::new();
    for (algo, variant) in
        [("sac", ""), ("pe-sac", ""), ("pe-sac", "-model-1-layer"), ("rew-pe-sac", "")]
    {
        for seed in [1, 2] {
            let name = format!("{algo}-InvertedPendulum-v5{variant}-seed{seed}");
            let s = summary(&out.join(&name));
            assert_eq!((s["algo"].as_str(), s["seed"].as_u64()), (Some(algo), Some(seed)), "{s}");
            assert_eq!(s["env_steps"], 300, "{name}");
            assert!(s["final_eval_return_mean"].as_f64().is_some_and(f64::is_finite), "{name}");
            runs.push(name);
        }
    }
    assert!(out.join("experiment.toml").exists(), "the experiment file is kept with its runs");
    let before: Vec<SystemTime> =
        runs.iter().map(|r| modified(&out.join(r).join("summary.json"))).collect();
    let second = experiment(&file, &out).output().unwrap();
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(stderr(&second).contains("8 finished, 0 to resume, 0 to start"), "{}", stderr(&second));
    let after: Vec<SystemTime> =
        runs.iter().map(|r| modified(&out.join(r).join("summary.json"))).collect();
    assert_eq!(before, after, "a finished run was run again");
    assert!(runs.iter().all(|r| starts(&out, r).len() == 1));

    let report = Command::new(bin("rewsac")).arg("report").arg(&out).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let table = std::fs::read_to_string(out.join("report/table.md")).unwrap();
    // The performance table, then Welch's tests: blocks of `|` lines.
    let blocks: Vec<Vec<&str>> = table
        .split("\n\n")
        .map(|b| b.lines().filter(|l| l.starts_with('|')).collect::<Vec<_>>())
        .filter(|b| !b.is_empty())
        .collect();
    let lines = &blocks[0];
    assert_eq!(lines[0], "| task | sac | pe-sac | pe-sac-model-1-layer | rew-pe-sac |", "{table}");
    assert_eq!(lines.len(), 3, "a header, its rule and one row per task: {table}");
    assert!(lines[2].starts_with("| InvertedPendulum-v5 |"), "{table}");
    let tests: Vec<&str> = blocks[1][2..].iter().map(|l| l.split(" | ").nth(1).unwrap()).collect();
    let pairs = ["pe-sac vs sac", "pe-sac-model-1-layer vs pe-sac", "rew-pe-sac vs pe-sac"];
    assert_eq!(tests, pairs.map(|p| format!("{p} (n = 2, 2)")), "the claimed pairs: {table}");
    // The CSV's SAC cell from the runs' own evaluations (all within the last 5000 steps).
    let final_return = |run: &str| {
        let evals = std::fs::read_to_string(out.join(run).join("metrics/eval.jsonl")).unwrap();
        let values: Vec<f64> = evals
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap()["return_mean"].as_f64().unwrap())
            .collect();
        values.iter().sum::<f64>() / values.len() as f64
    };
    let sac = [1, 2].map(|seed| final_return(&format!("sac-InvertedPendulum-v5-seed{seed}")));
    let csv = std::fs::read_to_string(out.join("report/table.csv")).unwrap();
    let row: Vec<&str> = csv.lines().find(|l| l.contains(",sac,")).unwrap().split(',').collect();
    assert_eq!(row[2], "2");
    let mean: f64 = row[3].parse().unwrap();
    assert!((mean - (sac[0] + sac[1]) / 2.0).abs() < 1e-9, "{csv}");
    // The Results section: provenance, the table, and links that reach the figures.
    let results = std::fs::read_to_string(out.join("report/results.md")).unwrap();
    assert!(results.starts_with("## Results\n"), "{results}");
    for part in [
        "- **Report made on:** ",
        "logical CPUs",
        "MuJoCo 3.",
        "rustc ",
        "(8 runs)",
        table.as_str(),
    ] {
        assert!(results.contains(part), "no {part:?} in {results}");
    }
    let readme = out.join("README.md");
    let markers = "<!-- rewsac report: begin -->\nold\n<!-- rewsac report: end -->";
    std::fs::write(&readme, format!("# Title\n\n{markers}\n\n## After\n")).unwrap();
    let into = Command::new(bin("rewsac"))
        .args(["report".as_ref(), out.as_os_str(), "--readme".as_ref(), readme.as_os_str()])
        .output()
        .unwrap();
    assert!(into.status.success(), "{}", stderr(&into));
    let text = std::fs::read_to_string(&readme).unwrap();
    assert!(text.starts_with("# Title\n\n<!-- rewsac report: begin -->\n## Results\n"), "{text}");
    assert!(text.ends_with("<!-- rewsac report: end -->\n\n## After\n") && !text.contains("old"));
    let link = text.split("](").nth(1).and_then(|rest| rest.split(')').next()).unwrap();
    assert_eq!(link, "report/curves-InvertedPendulum-v5.png", "relative to the README: {text}");
    std::fs::write(&readme, "# no markers\n").unwrap();
    let unmarked = Command::new(bin("rewsac"))
        .args(["report".as_ref(), out.as_os_str(), "--readme".as_ref(), readme.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(unmarked.status.code(), Some(1));
    assert!(stderr(&unmarked).contains("lacks the marker lines"), "{}", stderr(&unmarked));
    // The same runs split over two experiment directories give the same table; a run in both
    // is refused.
    let parts = [out_dir("smoke-part-a"), out_dir("smoke-part-b")];
    for (i, run) in runs.iter().enumerate() {
        let part = &parts[usize::from(run.contains("model-1-layer") || run.starts_with("rew"))];
        std::fs::create_dir_all(part).unwrap();
        let copied = Command::new("cp").arg("-r").arg(out.join(run)).arg(part).status().unwrap();
        assert!(copied.success(), "copy {i}");
    }
    let split = Command::new(bin("rewsac")).arg("report").args(&parts).output().unwrap();
    assert!(split.status.success(), "{}", stderr(&split));
    assert_eq!(std::fs::read_to_string(parts[0].join("report/table.md")).unwrap(), table);
    let twice = Command::new(bin("rewsac")).arg("report").args([&out, &parts[1]]).output().unwrap();
    assert_eq!(twice.status.code(), Some(1));
    assert!(stderr(&twice).contains("a grid cell counts once"), "{}", stderr(&twice));
    // Learning curves (also by model depth), critic loss and ReW-PE-SAC's weights: whole PNGs,
    // not blank.
    let figures = [
        "curves",
        "critic-loss",
        "model-depth",
        "weights",
        "weight-by-depth",
        "weight-by-temperature",
    ];
    for figure in figures {
        let path = out.join(format!("report/{figure}-InvertedPendulum-v5.png"));
        let file = std::fs::File::open(&path).unwrap();
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((frame.width, frame.height), (960, 600), "{}", path.display());
        let colours: std::collections::HashSet<&[u8]> = pixels.chunks(3).collect();
        assert!(colours.len() > 10, "{} has {} colours", path.display(), colours.len());
    }
}

#[test]
fn an_interrupted_experiment_resumes_its_run_and_keeps_its_finished_ones() {
    let out = out_dir("interrupted");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("two-seeds.toml");
    let grid = "[experiment]\npreset = \"smoke\"\nsteps = 30000\njobs = 1\n\
                sets = [\"checkpoint.every=100\", \"log.train_every=100\"]\n\
                [grid]\nalgos = [\"sac\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1, 2]\n";
    std::fs::write(&file, grid).unwrap();
    let runs = out.join("runs");
    let (done, interrupted) = ("sac-InvertedPendulum-v5-seed1", "sac-InvertedPendulum-v5-seed2");
    let mut child =
        experiment(&file, &runs).args(["--jobs", "1"]).stderr(Stdio::piped()).spawn().unwrap();
    // Once the first run is finished and the second has trained a little, stop the experiment.
    let start = Instant::now();
    let train_rows = runs.join(interrupted).join("metrics/train.jsonl");
    while !(runs.join(done).join("summary.json").exists()
        && std::fs::read_to_string(&train_rows).is_ok_and(|t| t.lines().count() >= 2))
    {
        assert!(child.try_wait().unwrap().is_none(), "the experiment ended before it was stopped");
        assert!(start.elapsed() < Duration::from_secs(120), "the second run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let finished_at = modified(&runs.join(done).join("summary.json"));
    assert!(
        Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap().success()
    );
    let stopped = child.wait_with_output().unwrap();
    assert_eq!(stopped.status.code(), Some(130), "{}", stderr(&stopped));
    assert!(stderr(&stopped).contains("1 of 2 runs not finished"), "{}", stderr(&stopped));
    let again = format!(
        "continue with: rewsac experiment {} --out {} --jobs 1",
        file.display(),
        runs.display()
    );
    assert!(stderr(&stopped).contains(&again), "{}", stderr(&stopped));
    assert!(!runs.join(interrupted).join("summary.json").exists(), "stopped too late to test");

    // Resumed on both cores: the thread count of a run may change, its results may not.
    let resumed = experiment(&file, &runs).args(["--threads", "2"]).output().unwrap();
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert!(
        stderr(&resumed).contains("1 finished, 1 to resume, 0 to start"),
        "{}",
        stderr(&resumed)
    );
    assert_eq!(modified(&runs.join(done).join("summary.json")), finished_at);
    assert_eq!(starts(&runs, done).len(), 1, "the finished run was started again");
    let second: Vec<String> = starts(&runs, interrupted);
    assert_eq!(second, ["== rewsac train (new)", "== rewsac train --resume --threads 2"]);
    assert_eq!(summary(&runs.join(interrupted))["env_steps"], 30000);
}

#[test]
fn a_kept_run_of_another_config_is_refused_and_left_as_it_is_but_thread_counts_may_differ() {
    let out = out_dir("changed");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("one-run.toml");
    let grid = |sets: &str| {
        format!(
            "[experiment]\npreset = \"smoke\"\nsteps = 300\nsets = [{sets}]\n\
             [grid]\nalgos = [\"sac\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1]\n"
        )
    };
    std::fs::write(&file, grid("")).unwrap();
    let runs = out.join("runs");
    let first = experiment(&file, &runs).output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    let run = runs.join("sac-InvertedPendulum-v5-seed1");
    let finished_at = modified(&run.join("summary.json"));

    std::fs::write(&file, grid("\"sac.lr=3e-4\"")).unwrap();
    let changed = experiment(&file, &runs).output().unwrap();
    assert_eq!(changed.status.code(), Some(1), "{}", stderr(&changed));
    let message = stderr(&changed);
    assert!(message.contains("run sac-InvertedPendulum-v5-seed1"), "{message}");
    assert!(message.contains("sac.lr: 0.001 → 0.0003"), "{message}");
    assert!(message.contains("move the directory away"), "{message}");
    assert_eq!(modified(&run.join("summary.json")), finished_at, "the kept run was touched");
    assert_eq!(starts(&runs, "sac-InvertedPendulum-v5-seed1").len(), 1);

    // Thread counts set speed, not results: a run kept from one thread stands for two.
    std::fs::write(&file, grid("")).unwrap();
    let threads = experiment(&file, &runs).args(["--threads", "2"]).output().unwrap();
    assert!(threads.status.success(), "{}", stderr(&threads));
    assert!(
        stderr(&threads).contains("1 finished, 0 to resume, 0 to start"),
        "{}",
        stderr(&threads)
    );
}

#[test]
fn a_run_another_process_holds_is_left_alone() {
    let out = out_dir("held");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("two-seeds.toml");
    let grid = "[experiment]\npreset = \"smoke\"\nsteps = 300\n\
                [grid]\nalgos = [\"sac\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1, 2]\n";
    std::fs::write(&file, grid).unwrap();
    let runs = out.join("runs");
    // This test process plays the other one, holding seed 2's directory before it has a config.
    let held = runs.join("sac-InvertedPendulum-v5-seed2");
    let lock = rewsac_common::train::RunDir::at(&held).lock().unwrap();
    let first = experiment(&file, &runs).output().unwrap();
    assert_eq!(first.status.code(), Some(75), "{}", stderr(&first));
    let message = stderr(&first);
    assert!(message.contains("1 to start, 1 running in another process"), "{message}");
    assert!(message.contains("another process is running them"), "{message}");
    assert!(runs.join("sac-InvertedPendulum-v5-seed1/summary.json").exists(), "{message}");
    assert!(held.join("run.lock").exists() && !held.join("config.toml").exists());
    // The report says which run of the grid its table lacks.
    let report = Command::new(bin("rewsac")).arg("report").arg(&runs).output().unwrap();
    assert!(report.status.success(), "{}", stderr(&report));
    let results = std::fs::read_to_string(runs.join("report/results.md")).unwrap();
    let lacks = "Of the 2 runs of the grid in its `experiment.toml`, these are not in the table yet: \
                 `sac-InvertedPendulum-v5-seed2`.";
    assert!(results.contains(lacks), "{results}");
    drop(lock);
    let second = experiment(&file, &runs).output().unwrap();
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(held.join("summary.json").exists());
}

/// A grid goes on with the build it started with when its executable is replaced or removed
/// beside it, as `cargo build` does while an experiment runs.
#[test]
fn a_grid_outlives_a_rebuild_of_its_executable() {
    let out = out_dir("rebuilt");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("two-seeds.toml");
    let grid = "[experiment]\npreset = \"smoke\"\nsteps = 30000\njobs = 1\n\
                [grid]\nalgos = [\"sac\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1, 2]\n";
    std::fs::write(&file, grid).unwrap();
    let exe = out.join("rewsac");
    std::fs::copy(bin("rewsac"), &exe).unwrap();
    let runs = out.join("runs");
    let mut child = Command::new(&exe)
        .arg("experiment")
        .arg(&file)
        .arg("--out")
        .arg(&runs)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let first = runs.join("sac-InvertedPendulum-v5-seed1");
    let start = Instant::now();
    while !first.join("config.toml").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the experiment ended early");
        assert!(start.elapsed() < Duration::from_secs(120), "the first run did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::fs::remove_file(&exe).unwrap();
    assert!(!first.join("summary.json").exists(), "removed too late to test");
    let done = child.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", stderr(&done));
    assert_eq!(summary(&runs.join("sac-InvertedPendulum-v5-seed2"))["env_steps"], 30000);
}

/// A run stopped by a signal sent to it, not to the experiment, is named as such, and the
/// next call resumes it.
#[test]
fn a_run_stopped_from_outside_is_named_and_resumed_next_time() {
    let out = out_dir("signalled");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("one-run.toml");
    let grid = "[experiment]\npreset = \"smoke\"\nsteps = 30000\n\
                [grid]\nalgos = [\"sac\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1]\n";
    std::fs::write(&file, grid).unwrap();
    let runs = out.join("runs");
    let run = runs.join("sac-InvertedPendulum-v5-seed1");
    let mut child = experiment(&file, &runs).stderr(Stdio::piped()).spawn().unwrap();
    // The run's lock names its process once the run has begun (config.toml is written after).
    let start = Instant::now();
    while !run.join("config.toml").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the experiment ended early");
        assert!(start.elapsed() < Duration::from_secs(120), "the run did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    let pid = std::fs::read_to_string(run.join("run.lock")).unwrap().trim().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let stopped = child.wait_with_output().unwrap();
    assert_eq!(stopped.status.code(), Some(130), "{}", stderr(&stopped));
    let message = stderr(&stopped);
    assert!(message.contains("1 of them stopped by a signal sent to the run"), "{message}");
    assert!(!message.contains("another process"), "{message}");
    assert!(!run.join("summary.json").exists(), "stopped too late to test");

    let again = experiment(&file, &runs).output().unwrap();
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(stderr(&again).contains("0 finished, 1 to resume"), "{}", stderr(&again));
    assert_eq!(summary(&run)["env_steps"], 30000);
}
