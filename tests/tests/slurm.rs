//! `rewsac experiment --slurm` on a real single-node Slurm cluster (slurmctld and slurmd
//! started by `deploy/slurm/local-cluster.sh`, real `sbatch`, `scontrol` and `scancel`): the
//! smoke grid through Slurm ends with the summaries and parameter checksums of the same grid
//! run locally and is not submitted twice; a run requeued twice mid-way (from outside with
//! `scontrol requeue`, and by itself after `scancel --signal=TERM --batch`) resumes from its
//! checkpoint each time and ends bit-identical to an uninterrupted run; a failed run is
//! reported by `--status` with its log line; and bad input (no `sbatch`, an unknown partition,
//! a file changed after submission) is refused with the reason.
//!
//! One test, so the cluster is started once and stopped at the end, also when it fails. When
//! Slurm cannot be installed or started here, the test fails and says why.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use rewsac_tests::{bin, stderr};
use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The local cluster, stopped when dropped.
struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    fn start() -> Self {
        let dir =
            Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("slurm-{}", std::process::id()));
        let out = Command::new(root().join("deploy/slurm/local-cluster.sh"))
            .arg("start")
            .env("REWSAC_SLURM_DIR", &dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "the local Slurm cluster could not be started, so the Slurm tests cannot run: {}",
            stderr(&out)
        );
        Self { dir }
    }

    fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    /// A Slurm command against this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf());
        c
    }

    fn rewsac(&self, args: &[&str]) -> Output {
        let mut c = self.command(bin("rewsac").to_str().unwrap());
        c.args(args).output().unwrap()
    }

    /// `scontrol` with `args`, which must succeed.
    fn scontrol(&self, args: &[&str]) {
        let out = self.command("scontrol").args(args).output().unwrap();
        assert!(out.status.success(), "scontrol {args:?}: {}", stderr(&out));
    }

    /// The state of job (or array task) `id`, as `squeue` gives it.
    fn state(&self, id: &str) -> String {
        let out = self
            .command("squeue")
            .args(["-h", "-t", "all", "-o", "%T", "-j", id])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    /// Waits until requeued task `id` is pending, then lifts Slurm's hold on it (22.05 holds a
    /// requeued job for 121 s).
    fn release(&self, id: &str) {
        wait_for(&format!("{id} pending after its requeue"), 60, || self.state(id) == "PENDING");
        self.scontrol(&["update", &format!("jobid={id}"), "StartTime=now"]);
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("deploy/slurm/local-cluster.sh"))
            .arg("stop")
            .env("REWSAC_SLURM_DIR", &self.dir)
            .output();
    }
}

fn wait_for(what: &str, seconds: u64, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < Duration::from_secs(seconds), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn out_dir(name: &str) -> PathBuf {
    let p =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("slurm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn summary(run: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap()
}

/// What a run computed: everything of its summary but the timings and the build.
fn result(run: &Path) -> Value {
    let mut s = summary(run);
    for timing in ["wall_s", "build"] {
        s.as_object_mut().unwrap().remove(timing);
    }
    s
}

/// `--status` until every run is finished (or a timeout); the last status text.
fn wait_finished(cluster: &Cluster, file: &Path, out: &Path, runs: usize, seconds: u64) -> String {
    let mut text = String::new();
    wait_for(&format!("{runs} runs finished in {}", out.display()), seconds, || {
        let status = cluster.rewsac(&[
            "experiment",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--status",
        ]);
        text = String::from_utf8_lossy(&status.stdout).into_owned();
        text.contains(&format!("{runs} of {runs} runs finished"))
    });
    text
}

/// The job id `--slurm` reports.
fn job_id(submit: &Output) -> String {
    let text = stderr(submit);
    let after = text.split("submitted job array ").nth(1).unwrap_or_else(|| panic!("{text}"));
    after.split(':').next().unwrap().to_string()
}

/// A one-run grid of `steps` env steps, checkpointing every 100, in `dir`.
fn one_run_grid(dir: &Path, algo: &str, steps: u64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join("one.toml");
    std::fs::write(
        &file,
        format!(
            "[experiment]\npreset = \"smoke\"\nsteps = {steps}\nsets = [\"checkpoint.every=100\"]\n\n\
             [grid]\nalgos = [\"{algo}\"]\ntasks = [\"InvertedPendulum-v5\"]\nseeds = [1]\n"
        ),
    )
    .unwrap();
    file
}

#[test]
fn grids_run_through_slurm_survive_requeues_and_report_failures() {
    let cluster = Cluster::start();

    // The smoke grid, through Slurm and locally: the same runs, bit for bit.
    let smoke = root().join("deploy/experiments/smoke.toml");
    let (local, through) = (out_dir("smoke-local"), out_dir("smoke-slurm"));
    let run_local =
        cluster.rewsac(&["experiment", smoke.to_str().unwrap(), "--out", local.to_str().unwrap()]);
    assert!(run_local.status.success(), "{}", stderr(&run_local));
    let submit = cluster.rewsac(&[
        "experiment",
        smoke.to_str().unwrap(),
        "--out",
        through.to_str().unwrap(),
        "--slurm",
    ]);
    assert!(submit.status.success(), "{}", stderr(&submit));
    let status = wait_finished(&cluster, &smoke, &through, 8, 600);
    let names: Vec<String> = std::fs::read_dir(&local)
        .unwrap()
        .flatten()
        .filter(|e| e.path().join("summary.json").exists())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 8, "{names:?}");
    for name in &names {
        assert_eq!(result(&through.join(name)), result(&local.join(name)), "{name}\n{status}");
    }
    let again = cluster.rewsac(&[
        "experiment",
        smoke.to_str().unwrap(),
        "--out",
        through.to_str().unwrap(),
        "--slurm",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(
        stderr(&again).contains("nothing to submit: 8 of 8 runs finished"),
        "{}",
        stderr(&again)
    );

    // Preemption: requeued from outside, then signalled as at a time limit; each time the run
    // goes on from its checkpoint.
    let work = out_dir("requeue");
    let file = one_run_grid(&work, "pe-sac", 3000);
    let (reference, queued) = (work.join("reference"), work.join("queued"));
    let uninterrupted = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        reference.to_str().unwrap(),
    ]);
    assert!(uninterrupted.status.success(), "{}", stderr(&uninterrupted));
    let submit = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        queued.to_str().unwrap(),
        "--slurm",
    ]);
    assert!(submit.status.success(), "{}", stderr(&submit));
    let task = format!("{}_0", job_id(&submit));
    let run = queued.join("pe-sac-InvertedPendulum-v5-seed1");
    let log = queued.join("logs/pe-sac-InvertedPendulum-v5-seed1.log");
    let checkpointed_past = |step: u64| {
        let text = std::fs::read_to_string(run.join("metrics/train.jsonl")).unwrap_or_default();
        let last = text.lines().last().and_then(|l| serde_json::from_str::<Value>(l).ok());
        run.join("checkpoints/latest.bin").exists()
            && last.is_some_and(|r| r["env_step"].as_u64().is_some_and(|s| s >= step))
    };
    wait_for("a checkpoint past step 500", 300, || checkpointed_past(500));
    cluster.scontrol(&["requeue", &task]);
    cluster.release(&task);
    wait_for("the first resume", 120, || {
        std::fs::read_to_string(&log).unwrap_or_default().matches("restart 1)").count() == 1
            && cluster.state(&task) == "RUNNING"
    });
    wait_for("a checkpoint past step 1500", 300, || checkpointed_past(1500));
    let term =
        cluster.command("scancel").args(["--signal=TERM", "--batch", &task]).output().unwrap();
    assert!(term.status.success(), "{}", stderr(&term));
    cluster.release(&task);
    let status = wait_finished(&cluster, &file, &queued, 1, 300);
    assert_eq!(result(&run), result(&reference.join("pe-sac-InvertedPendulum-v5-seed1")));
    let text = std::fs::read_to_string(&log).unwrap();
    let starts: Vec<&str> = text.lines().filter(|l| l.starts_with("== rewsac")).collect();
    assert_eq!(starts.len(), 3, "one start and one resume per requeue: {starts:?}");
    assert!(
        starts[0].contains("(new)") && starts[1..].iter().all(|l| l.contains("--resume")),
        "{starts:?}"
    );
    assert!(status.contains("requeued 2 times"), "{status}");
    let out = std::fs::read_to_string(queued.join("slurm/task-0.out")).unwrap();
    assert!(out.contains("requeued slurm job"), "the run requeued itself after the TERM: {out}");

    // A failed run: its checkpoint is broken before it is submitted.
    let broken = out_dir("broken");
    let file = one_run_grid(&broken, "sac", 100_000);
    let dir = broken.join("runs");
    let mut child = cluster
        .command(bin("rewsac").to_str().unwrap())
        .args(["experiment", file.to_str().unwrap(), "--out", dir.to_str().unwrap(), "--run", "0"])
        .spawn()
        .unwrap();
    let checkpoint = dir.join("sac-InvertedPendulum-v5-seed1/checkpoints/latest.bin");
    wait_for("a first checkpoint", 120, || checkpoint.exists());
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    assert_eq!(child.wait().unwrap().code(), Some(130), "a TERM checkpoints and stops the run");
    std::fs::write(&checkpoint, b"torn").unwrap();
    let submit = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--slurm",
    ]);
    assert!(submit.status.success(), "{}", stderr(&submit));
    let task = format!("{}_0", job_id(&submit));
    wait_for("the broken run's job to end", 120, || cluster.state(&task) == "FAILED");
    let status = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--status",
    ]);
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains("failed with exit status: 1")
            && text.contains("not a complete rewsac checkpoint"),
        "{text}"
    );

    // Bad input.
    let grid = out_dir("bad");
    let file = one_run_grid(&grid, "sac", 300);
    let out = grid.join("runs");
    let no_sbatch = cluster
        .command(bin("rewsac").to_str().unwrap())
        .args(["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--slurm"])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert!(!no_sbatch.status.success());
    assert!(
        stderr(&no_sbatch).contains("sbatch is not on PATH")
            && stderr(&no_sbatch).contains("local-cluster.sh"),
        "{}",
        stderr(&no_sbatch)
    );
    let partition = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--slurm",
        "--partition",
        "nosuch",
    ]);
    assert!(!partition.status.success());
    let text = stderr(&partition);
    assert!(
        text.contains("sbatch refused")
            && text.contains("sac-InvertedPendulum-v5-seed1")
            && text.contains("partition"),
        "{text}"
    );
    let submit = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--slurm",
        "--sbatch=--hold",
    ]);
    assert!(submit.status.success(), "{}", stderr(&submit));
    std::fs::write(
        &file,
        std::fs::read_to_string(&file).unwrap().replace("steps = 300", "steps = 400"),
    )
    .unwrap();
    let changed = cluster.rewsac(&[
        "experiment",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--run",
        "0",
    ]);
    assert!(!changed.status.success());
    assert!(
        stderr(&changed).contains("changed after the grid was submitted"),
        "{}",
        stderr(&changed)
    );
    let _ = cluster.command("scancel").arg(job_id(&submit)).output();
}
