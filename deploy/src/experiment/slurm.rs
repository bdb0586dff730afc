//! `rewsac experiment FILE --slurm`: the grid as one Slurm job array, an array task per run
//! not yet finished, each executing `rewsac experiment FILE --run I` (see [`super::single`]).
//!
//! Everything is kept under `<experiment dir>/slurm/`: the experiment file as submitted
//! (`experiment.toml`, which a task compares with the file it is given, so a grid edited after
//! submission is refused rather than half-run with other settings), each submission's script
//! (`array-<n>.sh`) and `submissions.jsonl` (job id, the runs it holds), and the array tasks'
//! own output (`task-<index>.out`; each run's training log stays in `logs/<run>.log`).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::plan::{Plan, RunSpec, Runner, SlurmTable, State};

/// Seconds before the time limit at which a run is told to checkpoint and requeue.
const DEFAULT_GRACE_S: u64 = 120;

/// The `--slurm` options given as flags; each wins over the file's `[slurm]` key.
#[derive(clap::Args, Debug, Default)]
pub struct SlurmFlags {
    /// With --slurm: the partition.
    #[arg(long)]
    partition: Option<String>,
    /// With --slurm: each run's time limit, e.g. 04:00:00.
    #[arg(long)]
    time: Option<String>,
    /// With --slurm: array tasks at a time (the array's %N).
    #[arg(long)]
    concurrency: Option<usize>,
    /// With --slurm: cores of each run's job.
    #[arg(long)]
    cpus_per_run: Option<usize>,
    /// With --slurm: memory of each run's job, e.g. 4G.
    #[arg(long)]
    mem: Option<String>,
    /// With --slurm: seconds before the time limit at which a run checkpoints and requeues.
    #[arg(long)]
    grace_s: Option<u64>,
    /// With --slurm: one more #SBATCH line, given as its option (repeatable).
    #[arg(long = "sbatch", value_name = "OPTION")]
    extra: Vec<String>,
}

impl SlurmFlags {
    /// The file's table with these flags over it.
    fn over(&self, file: &SlurmTable) -> SlurmTable {
        SlurmTable {
            partition: self.partition.clone().or_else(|| file.partition.clone()),
            time: self.time.clone().or_else(|| file.time.clone()),
            concurrency: self.concurrency.or(file.concurrency),
            cpus_per_run: self.cpus_per_run.or(file.cpus_per_run),
            mem: self.mem.clone().or_else(|| file.mem.clone()),
            grace_s: self.grace_s.or(file.grace_s),
            extra: file.extra.iter().chain(&self.extra).cloned().collect(),
        }
    }
}

/// One submission, a line of `submissions.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Submission {
    /// The array's job id.
    pub job_id: String,
    /// The grid indices it holds (its array task ids).
    pub runs: Vec<usize>,
    /// Its script.
    pub script: PathBuf,
}

/// `<experiment dir>/slurm`.
pub fn dir(plan: &Plan) -> PathBuf {
    plan.out.join("slurm")
}

/// The experiment file as it was submitted.
pub fn submitted_file(plan: &Plan) -> PathBuf {
    dir(plan).join("experiment.toml")
}

/// Every submission so far (none if the grid was never submitted).
///
/// # Errors
/// If `submissions.jsonl` exists but cannot be read.
pub fn submissions(plan: &Plan) -> anyhow::Result<Vec<Submission>> {
    let path = dir(plan).join("submissions.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => anyhow::bail!("cannot read {}: {e}", path.display()),
    };
    (text.lines().filter(|l| !l.trim().is_empty()))
        .map(|l| serde_json::from_str(l).with_context(|| format!("{} is damaged", path.display())))
        .collect()
}

/// The Slurm state of each array task of `submissions` that Slurm still knows (`squeue`):
/// (grid index, state such as `PENDING` or `RUNNING`, reason).
pub fn queued(submissions: &[Submission]) -> Vec<(usize, String, String)> {
    if submissions.is_empty() {
        return Vec::new();
    }
    let ids: Vec<&str> = submissions.iter().map(|s| s.job_id.as_str()).collect();
    let Ok(out) = Command::new("squeue")
        .args(["-h", "-r", "-t", "all", "-o", "%i|%T|%r", "-j", &ids.join(",")])
        .output()
    else {
        return Vec::new();
    };
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut parts = l.split('|');
            let id = parts.next()?;
            let (job, task) = id.split_once('_')?;
            ids.contains(&job).then_some(())?;
            let state = parts.next()?.to_string();
            Some((task.parse().ok()?, state, parts.next().unwrap_or("").to_string()))
        })
        .collect()
}

/// Whether a Slurm job state means the task will still run or is running.
pub fn is_active(state: &str) -> bool {
    matches!(
        state,
        "PENDING"
            | "RUNNING"
            | "REQUEUED"
            | "REQUEUE_HOLD"
            | "REQUEUE_FED"
            | "CONFIGURING"
            | "COMPLETING"
            | "SUSPENDED"
            | "RESIZING"
            | "SIGNALING"
            | "STAGE_OUT"
    )
}

/// Submits every run of `plan` that is not finished nor queued already, as one job array;
/// with `dry_run`, prints the script instead.
///
/// # Errors
/// If `sbatch` is missing or refuses the array (its message is relayed, with the runs), or a
/// file cannot be written.
pub fn submit(plan: &Plan, file: &Path, flags: &SlurmFlags, dry_run: bool) -> anyhow::Result<()> {
    let options = flags.over(&plan.slurm);
    let states: Vec<State> = plan.runs.iter().map(RunSpec::state).collect::<Result<_, _>>()?;
    let earlier = submissions(plan)?;
    let active: Vec<usize> = (queued(&earlier).into_iter())
        .filter(|(_, state, _)| is_active(state))
        .map(|(i, _, _)| i)
        .collect();
    let todo: Vec<usize> = (0..plan.runs.len())
        .filter(|&i| states[i] != State::Finished && !active.contains(&i))
        .collect();
    let finished = states.iter().filter(|&&s| s == State::Finished).count();
    if todo.is_empty() {
        eprintln!(
            "rewsac experiment: nothing to submit: {finished} of {} runs finished, {} queued or running",
            plan.runs.len(),
            active.len()
        );
        return Ok(());
    }
    let number = earlier.len() + 1;
    let script_path = dir(plan).join(format!("array-{number}.sh"));
    let script = script(plan, file, &options, &todo)?;
    if dry_run {
        print!("{script}");
        return Ok(());
    }
    let sbatch = which("sbatch").ok_or_else(|| {
        anyhow::anyhow!(
            "sbatch is not on PATH: install Slurm's client (Debian: apt-get install slurm-client) \
             on a machine of the cluster, or start a single-node cluster on this one with \
             deploy/slurm/local-cluster.sh start"
        )
    })?;
    std::fs::create_dir_all(dir(plan))
        .with_context(|| format!("cannot create {}", dir(plan).display()))?;
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("cannot read the experiment file {}", file.display()))?;
    let frozen = submitted_file(plan);
    match std::fs::read_to_string(&frozen) {
        Ok(old) if old != text && !earlier.is_empty() && !active.is_empty() => anyhow::bail!(
            "{} differs from the file its queued runs were submitted with ({}): let them end or \
             cancel them (scancel {}) before submitting a changed grid",
            file.display(),
            frozen.display(),
            earlier.iter().map(|s| s.job_id.as_str()).collect::<Vec<_>>().join(" ")
        ),
        _ => std::fs::write(&frozen, &text)
            .with_context(|| format!("cannot write {}", frozen.display()))?,
    }
    std::fs::write(&script_path, &script)
        .with_context(|| format!("cannot write {}", script_path.display()))?;
    let out = Command::new(&sbatch)
        .arg("--parsable")
        .arg(&script_path)
        .output()
        .with_context(|| format!("cannot run {}", sbatch.display()))?;
    let names: Vec<&str> = todo.iter().map(|&i| plan.runs[i].name.as_str()).collect();
    if !out.status.success() {
        anyhow::bail!(
            "sbatch refused the array of {} run(s) ({}): {}",
            todo.len(),
            names.join(", "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job_id = stdout.trim().split(';').next().unwrap_or_default().to_string();
    if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
        anyhow::bail!("sbatch gave no job id: {}", stdout.trim());
    }
    let record = Submission { job_id: job_id.clone(), runs: todo.clone(), script: script_path };
    let path = dir(plan).join("submissions.jsonl");
    let mut line = serde_json::to_string(&record)?;
    line.push('\n');
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| f.write_all(line.as_bytes()))
        .with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!(
        "rewsac experiment: submitted job array {job_id}: {} run(s) ({finished} finished, {} \
         already queued); follow it with: rewsac experiment {} --out {} --status",
        todo.len(),
        active.len(),
        file.display(),
        plan.out.display()
    );
    Ok(())
}

/// The job-array script for the grid indices `todo`.
fn script(plan: &Plan, file: &Path, o: &SlurmTable, todo: &[usize]) -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("cannot find the rewsac executable's path")?;
    let absolute = |p: &Path| std::path::absolute(p).with_context(|| p.display().to_string());
    let (file, out) = (absolute(file)?, absolute(&plan.out)?);
    let cpus = match o.cpus_per_run {
        Some(n) => n,
        None => (plan.runs.iter().enumerate())
            .filter(|(i, _)| todo.contains(i))
            .map(|(_, r)| cores_of(r, plan.runner))
            .max()
            .unwrap_or(1),
    };
    let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut lines = vec![
        "#!/bin/bash".to_string(),
        format!("# rewsac experiment {} --slurm: one array task per run.", file.display()),
        format!("#SBATCH --job-name=rewsac-{stem}"),
        format!(
            "#SBATCH --array={}{}",
            ranges(todo),
            o.concurrency.map_or(String::new(), |n| format!("%{n}"))
        ),
        format!("#SBATCH --cpus-per-task={cpus}"),
        "#SBATCH --ntasks=1".to_string(),
        "#SBATCH --requeue".to_string(),
        format!("#SBATCH --signal=B:TERM@{}", o.grace_s.unwrap_or(DEFAULT_GRACE_S)),
        "#SBATCH --open-mode=append".to_string(),
        format!("#SBATCH --output={}/slurm/task-%a.out", out.display()),
    ];
    let optional = [("partition", &o.partition), ("time", &o.time), ("mem", &o.mem)];
    for (key, value) in optional {
        if let Some(v) = value {
            lines.push(format!("#SBATCH --{key}={v}"));
        }
    }
    lines.extend(o.extra.iter().map(|e| format!("#SBATCH {e}")));
    // exec: the run receives the TERM that `B:` sends the batch shell, not a shell that
    // would act on it only after its child returns.
    lines.push(format!(
        "exec {} experiment {} --out {} --run \"$SLURM_ARRAY_TASK_ID\"",
        quote(&exe),
        quote(&file),
        quote(&out)
    ));
    Ok(lines.join("\n") + "\n")
}

/// The cores a run uses: its threads, or one per process of a pipeline run.
fn cores_of(run: &RunSpec, runner: Runner) -> usize {
    match runner {
        Runner::Train => run.config.sac.threads.max(run.config.model.threads),
        Runner::Launch => crate::launch::pipeline_processes(&run.config, 1).len(),
    }
}

/// `0-3,5,7-8` for the sorted indices.
fn ranges(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        while i + 1 < indices.len() && indices[i + 1] == indices[i] + 1 {
            i += 1;
        }
        parts.push(if indices[i] == start {
            start.to_string()
        } else {
            format!("{start}-{}", indices[i])
        });
        i += 1;
    }
    parts.join(",")
}

/// `path` in single quotes for bash.
fn quote(path: &Path) -> String {
    format!("'{}'", path.display().to_string().replace('\'', r"'\''"))
}

/// `program` on PATH.
fn which(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(program)).find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_collapse_to_ranges() {
        assert_eq!(ranges(&[0, 1, 2, 3, 5, 7, 8]), "0-3,5,7-8");
        assert_eq!(ranges(&[4]), "4");
        assert_eq!(ranges(&[]), "");
    }

    #[test]
    fn quotes_survive_bash() {
        assert_eq!(quote(Path::new("/a b/it's")), r"'/a b/it'\''s'");
    }
}
