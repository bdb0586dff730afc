//! The segments of a run: every start and every resume appends a row to
//! `RUN_DIR/segments.jsonl` naming the machine it ran on, its CPU, the f32 GEMM kernel and the
//! build. A run is bit-reproducible only between machines with the same kernel (the `avx512`
//! and `avx2` kernels round differently in the last bit), so a run that was resumed on another
//! kernel (a cluster that mixes CPU kinds) says so in its summary instead of claiming it.

use std::io::Write as _;

use serde::{Deserialize, Serialize};

use super::run_dir::RunDir;

/// One start or resume of a run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    /// The env step it started at (0 for a fresh run).
    pub env_step: u64,
    /// The binary: version and commit.
    pub build: String,
    /// [`crate::nn::gemm_kernel`].
    pub gemm_kernel: String,
    /// The CPU's model name (`/proc/cpuinfo`), empty if unknown.
    pub cpu: String,
    /// The machine's name.
    pub host: String,
    /// The Slurm job that ran it (`<array job>_<task>` or `<job>`), if any.
    pub slurm_job: Option<String>,
}

impl Segment {
    /// The segment this process runs, from `env_step` on.
    pub fn here(env_step: u64, build: &str) -> Self {
        Self {
            env_step,
            build: build.to_string(),
            gemm_kernel: crate::nn::gemm_kernel().to_string(),
            cpu: cpu_model(),
            host: hostname(),
            slurm_job: slurm_job(),
        }
    }
}

/// The Slurm job this process runs in, as `scontrol` names it: `<array job>_<task>` for an
/// array task, else the job id; `None` outside Slurm.
pub fn slurm_job() -> Option<String> {
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    match (env("SLURM_ARRAY_JOB_ID"), env("SLURM_ARRAY_TASK_ID")) {
        (Some(job), Some(task)) => Some(format!("{job}_{task}")),
        _ => env("SLURM_JOB_ID"),
    }
}

/// `RUN_DIR/segments.jsonl`.
fn path(dir: &RunDir) -> std::path::PathBuf {
    dir.root().join("segments.jsonl")
}

/// Appends `segment` to the run's segments (synced, as a checkpoint is).
///
/// # Errors
/// If the file cannot be written.
pub fn append(dir: &RunDir, segment: &Segment) -> anyhow::Result<()> {
    let path = path(dir);
    let mut line = serde_json::to_string(segment)?;
    line.push('\n');
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| {
            f.write_all(line.as_bytes())?;
            f.sync_all()
        })
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// The run's segments in order (none for a run made before they were recorded).
///
/// # Errors
/// If the file exists but cannot be read, or a line is not a segment (named).
pub fn read(dir: &RunDir) -> anyhow::Result<Vec<Segment>> {
    let path = path(dir);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => anyhow::bail!("cannot read {}: {e}", path.display()),
    };
    (text.lines().enumerate())
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| anyhow::anyhow!("{} line {}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// The distinct GEMM kernels of `segments`, in the order they first ran.
pub fn kernels(segments: &[Segment]) -> Vec<String> {
    let mut kernels: Vec<String> = Vec::new();
    for s in segments {
        if !kernels.contains(&s.gemm_kernel) {
            kernels.push(s.gemm_kernel.clone());
        }
    }
    kernels
}

/// The CPU's model name, as `/proc/cpuinfo` gives it.
fn cpu_model() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    (info.lines())
        .find_map(|l| l.strip_prefix("model name")?.split_once(':').map(|(_, v)| v.trim()))
        .unwrap_or_default()
        .to_string()
}

/// The machine's name (`localhost` if unknown), fit for a file name.
pub fn hostname() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let name: String = (name.trim().chars())
        .map(|c| if c == '/' || c.is_whitespace() { '_' } else { c })
        .collect();
    if name.is_empty() { "localhost".to_string() } else { name }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn segment(step: u64, kernel: &str) -> Segment {
        Segment { env_step: step, gemm_kernel: kernel.into(), ..Segment::here(step, "test") }
    }

    #[test]
    fn segments_append_read_back_and_name_their_kernels() {
        let root = std::env::temp_dir().join(format!("rewsac-segments-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let dir = RunDir::at(&root);
        assert_eq!(read(&dir).unwrap(), Vec::new(), "a run without the file has none");
        let all = [segment(0, "avx512"), segment(500, "avx512"), segment(900, "avx2")];
        for s in &all {
            append(&dir, s).unwrap();
        }
        let back = read(&dir).unwrap();
        assert_eq!(back, all);
        assert_eq!(kernels(&back), ["avx512", "avx2"]);
        assert!(!back[0].host.is_empty());
        std::fs::write(root.join("segments.jsonl"), "{\"env_step\":0}\n").unwrap();
        let err = read(&dir).unwrap_err().to_string();
        assert!(err.contains("segments.jsonl line 1"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
