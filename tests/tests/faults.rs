//! Faults injected into `rewsac launch` on real processes and real iceoryx2 shared memory:
//! SIGKILL of every process kind and of the supervisor at pseudo-random instants of several
//! seeds, SIGSTOP (a hang), SIGTERM, a `/dev/shm` too small for the run, and a damaged
//! checkpoint part. Each names its cause, exits non-zero, and leaves no process and no
//! shared memory; the checkpoint written before it still loads.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rewsac_tests::run::*;
use rewsac_tests::{bin, stderr};

fn run_path(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    fresh_dir(root, &format!("faults-{name}-{}", std::process::id()))
}

/// SIGKILL of an actor mid-run: the supervisor names it and how it died, stops the others,
/// and leaves no process and no shared memory of the run.
#[test]
fn a_killed_actor_stops_the_run_cleanly() {
    let dir = run_path("killed");
    let (launch, run_id) = launch_training(&dir, "pe-sac");
    let pid = process_with(&dir, "--actor-id 1");
    assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
    let out = launch.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(message.contains("actor-1") && message.contains("killed by signal 9"), "{message}");
    assert!(message.contains("last lines"), "{message}");
    assert_nothing_left(&dir, &run_id);
    assert_checkpoint_loads(&dir, "pe-sac", false, "actor-1 killed");
}

/// A hang, not a death: each kind of process frozen with SIGSTOP in turn. The process that
/// gives up waiting is not blamed; the report names the frozen one as hung, with its pid,
/// last iteration and state, and nothing of the run is left.
#[test]
fn a_stopped_process_is_named_as_hung() {
    for victim in ["weight-meta", "learner", "model-trainer", "actor-1"] {
        let dir = run_path(&format!("hung-{victim}"));
        let args =
            ["--algo", "rew-pe-sac", "--task", "Hopper", "--actors", "2", "--steps", "100000"];
        let mut c = rewsac("launch", &dir, &args);
        c.args(["--set", "pipeline.deadline_s=5"]);
        let mut launch = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        let run_id = format!("{}-{}", dir.file_name().unwrap().to_string_lossy(), launch.id());
        wait_for_training(&dir, &mut launch);
        let needle = match victim {
            "actor-1" => "--actor-id 1".to_string(),
            name => format!("rewsac-{name} "),
        };
        let pid = process_with(&dir, &needle);
        assert!(Command::new("kill").args(["-STOP", &pid]).status().unwrap().success());
        let out = launch.wait_with_output().unwrap();
        let message = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{victim}: {message}");
        let named = format!("{victim} (pid {pid}) is hung");
        assert!(message.contains(&named), "{victim}: {message}");
        assert!(
            message.contains("stopped by a signal") && message.contains("last at iteration"),
            "{message}"
        );
        assert_nothing_left(&dir, &run_id);
        assert_checkpoint_loads(&dir, "rew-pe-sac", false, &format!("{victim} hung"));
    }
}

/// SIGKILL of each kind of process at pseudo-random instants of three seeds: the supervisor
/// names the process and the signal, stops the others and leaves nothing, and the checkpoint
/// written before the kill is intact (the first seed resumes from it); SIGKILL of the
/// supervisor itself takes its processes with it (PR_SET_PDEATHSIG), and they leave no shared
/// memory.
#[test]
fn a_sigkill_of_any_process_or_the_supervisor_leaves_nothing() {
    let victims = ["learner", "model-trainer", "weight-meta", "actor-0", "supervisor"];
    for seed in 1..=3u64 {
        for (case, victim) in victims.iter().enumerate() {
            let instant = kill_instant(seed, case as u64);
            let dir = run_path(&format!("sigkill-{seed}-{case}"));
            let (launch, run_id) = launch_training(&dir, "rew-pe-sac");
            std::thread::sleep(instant);
            let pid = match *victim {
                "supervisor" => launch.id().to_string(),
                "actor-0" => process_with(&dir, "--actor-id 0"),
                name => process_with(&dir, &format!("rewsac-{name} ")),
            };
            assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
            let out = launch.wait_with_output().unwrap();
            let case = format!("{victim}, seed {seed}, {instant:?} into training");
            if *victim == "supervisor" {
                assert_eq!(out.status.code(), None, "{case}: the supervisor was killed");
                let start = Instant::now();
                while !processes_of(&dir).is_empty() || !shm_of(&run_id).is_empty() {
                    let (left, shm) = (processes_of(&dir), shm_of(&run_id));
                    let late = start.elapsed() > Duration::from_secs(30);
                    assert!(!late, "{case}: left behind: {left:?} {shm:?}");
                    std::thread::sleep(Duration::from_millis(100));
                }
            } else {
                let message = stderr(&out);
                assert_eq!(out.status.code(), Some(1), "{case}: {message}");
                let named = format!("{victim} (pid {pid}) was killed by signal 9");
                assert!(message.contains(&named), "{case}: {message}");
                assert_nothing_left(&dir, &run_id);
            }
            assert_checkpoint_loads(&dir, "rew-pe-sac", seed == 1, &case);
        }
    }
}

/// The pseudo-random wait after training begins before case `case` of `seed` is killed:
/// 0–2.5 s, from a 64-bit LCG.
fn kill_instant(seed: u64, case: u64) -> Duration {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ case;
    for _ in 0..3 {
        state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    }
    Duration::from_millis((state >> 33) % 2500)
}

/// The pid of the process of the run in `dir` whose command line holds `needle`.
fn process_with(dir: &Path, needle: &str) -> String {
    let found = processes_of(dir).into_iter().find(|(_, c)| c.contains(needle));
    found.unwrap_or_else(|| panic!("no process of {} has {needle:?}", dir.display())).0
}

/// Once every process of the run in `dir` (`algo`, two actors, as `launch_training` starts
/// it) has written its part of some iteration, the newest such iteration is intact (each
/// part's header, length and checksum), and with `resume` the run resumes from it. A kill
/// can land before the first checkpoint is complete (some processes wrote their part, the
/// victim did not): then there is nothing to resume from, and a resume must say so.
fn assert_checkpoint_loads(dir: &Path, algo: &str, resume: bool, case: &str) {
    use rewsac_common::pipeline::parts::{latest_complete, latest_intact};
    use rewsac_common::train::RunDir;
    let mut processes = vec!["learner", "model-trainer", "actor-0", "actor-1"];
    if algo == "rew-pe-sac" {
        processes.push("weight-meta");
    }
    let run_dir = RunDir::at(dir);
    if latest_complete(&run_dir, &processes).is_none() {
        if resume {
            let refused = resume_refused(dir);
            let named = "has no iteration of which every process wrote its checkpoint part";
            assert!(refused.contains(named), "{case}: {refused}");
        }
        return;
    }
    let (at, passed_over) = latest_intact(&run_dir, &processes);
    assert!(at.is_some() && passed_over.is_empty(), "{case}: {at:?} {passed_over:?}");
    if resume {
        let resumed = resume_and_stop(dir);
        let from = format!("after iteration {}", at.unwrap_or_default());
        assert!(resumed.contains("resuming") && resumed.contains(&from), "{case}: {resumed}");
    }
}

/// `rewsac launch --resume dir` of a run that has nothing to resume from: it must exit 1
/// without starting anything. Its stderr.
fn resume_refused(dir: &Path) -> String {
    let out = Command::new(bin("rewsac")).args(["launch", "--resume"]).arg(dir).output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(processes_of(dir).is_empty(), "a refused resume started processes");
    message
}

/// A `/dev/shm` too small for the run's services (a 256 KiB tmpfs in a private mount
/// namespace, smaller than a container's default): refused before anything starts, with the
/// shared memory needed and free, the largest services and the keys that size them.
#[test]
fn a_dev_shm_too_small_is_refused_before_anything_starts() {
    let dir = run_path("tiny-shm");
    let rewsac = bin("rewsac");
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs /dev/shm && exec {} launch --preset smoke --algo rew-pe-sac --steps 2000 --run-dir {}",
        rewsac.display(),
        dir.display()
    );
    let out = Command::new("unshare").args(["-m", "sh", "-c", &script]).output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("of shared memory, more than the")
            && message.contains("free in /dev/shm (of 256.0 KiB)"),
        "{message}"
    );
    // The smoke preset's largest service, with the key that sizes it.
    let largest = "imagined/probe";
    assert!(message.contains(largest) && message.contains("`reweight.probe_rollouts`"));
    assert!(message.contains("--shm-size"), "{message}");
    assert!(!dir.exists(), "nothing was written");
    assert_eq!(processes_of(&dir), Vec::new(), "no process started");
}

/// The preflight's estimate of a run's shared memory is what its services take: no less
/// (else the check would pass runs that then die of SIGBUS) and not much more.
#[test]
fn the_shared_memory_estimate_bounds_what_the_services_take() {
    use rewsac_common::config::load_resolved;
    use rewsac_common::pipeline::shared_memory::run_services;
    let dir = run_path("shm-size");
    let (launch, run_id) = launch_training(&dir, "rew-pe-sac");
    let taken: u64 = shm_of(&run_id)
        .iter()
        .filter(|p| p.starts_with("/dev/shm"))
        .map(|p| std::fs::metadata(p).map_or(0, |m| m.len()))
        .sum();
    let config = load_resolved(&dir.join("config.toml")).unwrap();
    let task = rewsac_common::env::make_task(&config.run.task).unwrap();
    let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
    let processes = ["actor-0", "actor-1", "model-trainer", "weight-meta", "learner"];
    let estimate: u128 = run_services(&config, obs, act, &processes).iter().map(|s| s.bytes).sum();
    interrupt(launch);
    let taken = u128::from(taken);
    assert!(taken <= estimate, "the services take {taken} bytes, the estimate is {estimate}");
    assert!(estimate <= taken + taken / 10 + (256 << 10), "{estimate} for {taken} bytes");
    assert_nothing_left(&dir, &run_id);
}

/// A damaged checkpoint part (truncated after it was written): `--resume` names the file and
/// what is wrong with it, passes over that iteration and resumes from the one before.
#[test]
fn a_damaged_checkpoint_part_is_passed_over_on_resume() {
    let dir = run_path("damaged-part");
    let (launch, _) = launch_training(&dir, "rew-pe-sac");
    let parts = dir.join("checkpoints/parts");
    let iterations = || -> Vec<u64> {
        let mut found: Vec<u64> = std::fs::read_dir(&parts)
            .map(|d| d.flatten().collect::<Vec<_>>())
            .unwrap_or_default()
            .iter()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.strip_prefix("learner-")?.strip_suffix(".bin")?.parse().ok()
            })
            .collect();
        found.sort_unstable();
        found
    };
    let start = Instant::now();
    while iterations().len() < 2 {
        assert!(start.elapsed() < Duration::from_secs(120), "no two checkpoints appeared");
        std::thread::sleep(Duration::from_millis(50));
    }
    interrupt(launch);
    let all = iterations();
    let newest = *all.last().unwrap();
    let part = parts.join(format!("model-trainer-{newest:09}.bin"));
    let bytes = std::fs::read(&part).unwrap();
    std::fs::write(&part, &bytes[..bytes.len() / 2]).unwrap();
    let message = resume_and_stop(&dir);
    let passed = format!("passing over iteration {newest}'s checkpoint: {}", part.display());
    assert!(
        message.contains(&passed) && message.contains("not a complete rewsac checkpoint"),
        "{message}"
    );
    let previous = all[all.len() - 2];
    assert!(message.contains(&format!("after iteration {previous}")), "{message}");
}

/// SIGTERM (or Ctrl-C) to the supervisor stops every process and leaves nothing behind.
#[test]
fn sigterm_stops_every_process_and_leaves_nothing() {
    let dir = run_path("sigterm");
    let (launch, run_id) = launch_training(&dir, "rew-pe-sac");
    assert_eq!(processes_of(&dir).len(), 6, "the supervisor and its five processes");
    let message = interrupt(launch);
    assert!(message.contains("interrupted; every process is stopped"), "{message}");
    assert_nothing_left(&dir, &run_id);
}

/// SIGTERM while the model-trainer is in a model fit that would run for hours: the fit gives
/// up at once and every process stops within the supervisor's grace, none killed. Meanwhile
/// the status rows show the run at the end of its random steps, not at its start.
#[test]
fn an_interrupt_during_a_model_fit_stops_it_within_the_grace() {
    let dir = run_path("in-fit");
    let args = ["--algo", "rew-pe-sac", "--task", "Hopper", "--actors", "2"];
    let endless = ["--set", "model.max_epochs=100000000", "--set", "model.patience=100000000"];
    let mut c = rewsac("launch", &dir, &[&args[..], &endless[..]].concat());
    let mut launch = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let run_id = format!("{}-{}", dir.file_name().unwrap().to_string_lossy(), launch.id());
    let start = Instant::now();
    let learner_at_end_of_random_steps = |random_steps: u64| {
        let text = std::fs::read_to_string(dir.join("metrics/pipeline.jsonl")).unwrap_or_default();
        text.lines().any(|line| {
            let row: serde_json::Value = serde_json::from_str(line).unwrap_or_default();
            let steps = row["env_steps"].as_u64().unwrap_or(0);
            steps + 2 >= random_steps
        })
    };
    let random_steps = loop {
        if let Ok(config) = rewsac_common::config::load_resolved(&dir.join("config.toml")) {
            break config.sac.random_steps;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no config.toml appeared");
        std::thread::sleep(Duration::from_millis(20));
    };
    while !learner_at_end_of_random_steps(random_steps) {
        assert!(launch.try_wait().unwrap().is_none(), "the launch ended early");
        let late = start.elapsed() > Duration::from_secs(120);
        assert!(!late, "no status row showed the learner at {random_steps} env steps");
        std::thread::sleep(Duration::from_millis(100));
    }
    let fits = std::fs::read_to_string(dir.join("metrics/model.jsonl")).unwrap_or_default();
    assert!(fits.is_empty(), "the first fit is still running: {fits}");
    let message = interrupt(launch);
    assert!(!message.contains("did not stop"), "{message}");
    let log = std::fs::read_to_string(dir.join("logs/model-trainer.log")).unwrap();
    assert!(log.contains("model-trainer: stopped before the run's end"), "{log}");
    assert_nothing_left(&dir, &run_id);
}

/// A disk that fills up under a pipeline run (a 1 MiB tmpfs as the run directory, in a private
/// mount namespace): the process whose write failed is named with the cause and the fix, no
/// temporary file and no shared memory is left, and once there is room the run resumes from
/// its last complete checkpoint.
#[test]
fn a_full_disk_under_a_pipeline_run_is_named_and_the_run_resumes() {
    let mount = run_path("full-disk");
    std::fs::create_dir_all(&mount).unwrap();
    let (exe, run) = (bin("rewsac"), mount.join("run"));
    let script = format!(
        "mount -t tmpfs -o size=1m tmpfs {m} || exit 90; \
         {exe} launch --preset smoke --algo pe-sac --task Hopper --steps 100000 \
           --set checkpoint.every=100 --run-dir {r} 2>&1; echo \"exit=$?\"; \
         ls {r}/checkpoints/parts; \
         mount -o remount,size=64m {m}; \
         {exe} launch --resume {r} 2>&1 & p=$!; \
         while [ ! -s {r}/metrics/pipeline.jsonl ] || [ $(wc -l < {r}/metrics/pipeline.jsonl) -lt 2 ]; do sleep 0.2; done; \
         kill -TERM $p; wait $p; echo \"exit=$?\"",
        exe = exe.display(),
        m = mount.display(),
        r = run.display()
    );
    let out = Command::new("unshare").args(["-m", "sh", "-c", &script]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.code() != Some(90), "cannot mount a tmpfs here: {text}{}", stderr(&out));
    let (first, rest) = text.split_once("exit=").unwrap_or_else(|| panic!("{text}"));
    assert!(rest.starts_with('1'), "the full disk ends the run with status 1: {text}");
    assert!(first.contains("exited with status 1"), "the process is named: {text}");
    assert!(
        first.contains("No space left on device") && first.contains("free space on its disk"),
        "{text}"
    );
    let (listing, resumed) = rest.split_once("resuming").unwrap_or_else(|| panic!("{text}"));
    assert!(!listing.contains(".tmp"), "a partial temporary file is left: {text}");
    assert!(resumed.contains("after iteration"), "{text}");
    assert!(resumed.trim_end().ends_with("exit=130"), "the resumed run ran: {text}");
    assert_eq!(processes_of(&run), Vec::new(), "processes of the run remain");
    // Both supervisors' runs, by the run ids on their first lines.
    for line in text.lines().filter(|l| l.contains("(run id ")) {
        let run_id = line.split("(run id ").nth(1).and_then(|r| r.split(',').next()).unwrap();
        assert_eq!(shm_of(run_id), Vec::<PathBuf>::new(), "shared memory of {run_id} is left");
    }
}

/// SIGTERM as soon as the first process appears, while the others are still starting and
/// none has passed the start barrier: the run stops as an interrupted one (130), nothing left.
#[test]
fn a_sigterm_while_the_processes_start_stops_the_run_cleanly() {
    let dir = run_path("sigterm-at-start");
    let args = ["--algo", "rew-pe-sac", "--task", "Hopper", "--actors", "2"];
    let mut c = rewsac("launch", &dir, &args);
    let launch = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let run_id = format!("{}-{}", dir.file_name().unwrap().to_string_lossy(), launch.id());
    let start = Instant::now();
    while processes_of(&dir).len() < 2 {
        assert!(start.elapsed() < Duration::from_secs(60), "no process started");
        std::thread::sleep(Duration::from_millis(1));
    }
    let message = interrupt(launch);
    assert!(message.contains("interrupted; every process is stopped"), "{message}");
    assert_nothing_left(&dir, &run_id);
}
