//! The run directory of docs/design.md §7:
//!
//! ```text
//! RUN_DIR/config.toml            the fully resolved config
//! RUN_DIR/metrics/train.jsonl    losses, α, entropy, speed, every `log.train_every` steps
//! RUN_DIR/metrics/episodes.jsonl every finished training episode: return, length
//! RUN_DIR/metrics/eval.jsonl     every evaluation: mean ± std of the deterministic policy
//! RUN_DIR/metrics/model.jsonl    every ensemble fit (PE-SAC, ReW-PE-SAC)
//! RUN_DIR/metrics/weights.jsonl  every iteration's weights and meta step (ReW-PE-SAC)
//! RUN_DIR/metrics/probes.jsonl   the weights of probe sets by λ_e (ReW-PE-SAC)
//! RUN_DIR/metrics/resources.jsonl every checkpoint: env steps/s, fit share, memory, size
//! RUN_DIR/tensorboard/events.out.tfevents.*  every stream's numbers, per process (tensorboard.rs)
//! RUN_DIR/checkpoints/latest.bin the newest checkpoint (replaced atomically)
//! RUN_DIR/checkpoints/policy-<step>.bin  the policy at every checkpoint (nn::snapshot)
//! RUN_DIR/logs/                  process logs
//! RUN_DIR/summary.json           written when the run completes
//! RUN_DIR/segments.jsonl         every start and resume: machine, CPU, GEMM kernel, build
//! RUN_DIR/run.lock               held by the process running it (see [`RunLock`])
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::Config;

/// What a finished run reports (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `sac`, `pe-sac` or `rew-pe-sac`.
    pub algo: String,
    /// Task name.
    pub task: String,
    /// Seed.
    pub seed: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Gradient updates taken.
    pub updates: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Mean return of the last evaluation.
    pub final_eval_return_mean: f64,
    /// Standard deviation of the returns of the last evaluation.
    pub final_eval_return_std: f64,
    /// Best evaluation mean of the run.
    pub best_eval_return_mean: f64,
    /// Wall-clock seconds of training, summed over resumed segments.
    pub wall_s: f64,
    /// The binary that finished the run: version and commit, ` (modified)` if it was built
    /// from sources that differed from the commit (empty in summaries written before it existed).
    #[serde(default)]
    pub build: String,
    /// The f32 GEMM kernel the run computed with ([`crate::nn::gemm_kernel`]): runs are bit for
    /// bit reproducible on machines with the same kernel (SAC also across `avx512` and `avx2`).
    #[serde(default)]
    pub gemm_kernel: String,
    /// Every GEMM kernel the run's segments computed with, in order ([`super::segments`]):
    /// more than one means it was resumed on another kind of CPU, and its bits are not those
    /// of an uninterrupted run on either (empty in summaries written before they existed).
    #[serde(default)]
    pub gemm_kernels: Vec<String>,
    /// Checksums of the final parameters (see [`ParamChecksums`]); empty in summaries
    /// written before they existed.
    #[serde(default)]
    pub checksums: ParamChecksums,
}

/// [`crate::checksum::checksum`]s of a run's final parameters, as hex: what a `sync` pipeline run
/// and the single-process run of its config must share bit for bit.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParamChecksums {
    /// `θ_π`.
    pub policy: String,
    /// The critic snapshot: `θ_q`, `θ̄_q`, `log α`.
    pub critic: String,
    /// `θ_w` (ReW-PE-SAC).
    pub weights: Option<String>,
    /// The ensemble (PE-SAC, ReW-PE-SAC).
    pub ensemble: Option<String>,
}

/// A checksum as the summary writes it.
pub fn checksum_hex(values: &[f32]) -> String {
    format!("{:016x}", crate::checksum::checksum(values))
}

/// Paths of one run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

/// A run directory held by this process: an advisory lock on `RUN_DIR/run.lock`, which the
/// OS drops when the process ends, however it ends. While it is held no other process trains,
/// resumes or launches the run, so two writers never interleave its checkpoints and metrics.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

impl RunDir {
    /// The run directory at `root` (nothing is created).
    pub fn at(root: &Path) -> Self {
        Self { root: root.to_path_buf() }
    }

    /// Creates a fresh run directory; refuses one that already holds a run.
    pub fn create(root: &Path, config: &Config) -> anyhow::Result<Self> {
        let dir = Self::at(root);
        if dir.config_path().exists() {
            anyhow::bail!(
                "{} already holds a run (config.toml exists); continue it with --resume {0} or choose another --run-dir",
                root.display()
            );
        }
        for sub in [dir.metrics_dir(), dir.checkpoints_dir(), dir.logs_dir()] {
            std::fs::create_dir_all(&sub)
                .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", sub.display()))?;
        }
        write_atomically(&dir.config_path(), config.to_toml()?.as_bytes())?;
        Ok(dir)
    }

    /// Sets `run.steps` in the run's `config.toml` to `steps`, so that a run extended by
    /// `--resume --steps` keeps its new length when it is resumed again (the file's other keys
    /// stay as they are). Call it holding the lock.
    ///
    /// # Errors
    /// If `config.toml` cannot be read or written.
    pub fn record_steps(&self, steps: u64) -> anyhow::Result<()> {
        let mut config = crate::config::load_resolved(&self.config_path())?;
        if config.run.steps != steps {
            config.run.steps = steps;
            write_atomically(&self.config_path(), config.to_toml()?.as_bytes())?;
        }
        Ok(())
    }

    /// Takes the run's lock (making the directory if need be) for as long as the result
    /// lives, and writes this process's id into the lock file for the next one to name.
    ///
    /// # Errors
    /// If another process holds it (its id is named, with what to do), or the file cannot be
    /// made.
    pub fn lock(&self) -> anyhow::Result<RunLock> {
        std::fs::create_dir_all(&self.root)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", self.root.display()))?;
        let path = self.lock_path();
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("cannot open {}: {e}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                anyhow::bail!(
                    "{} is in use: process {} is running it; wait for it to end, or stop it \
                     (Ctrl-C or kill -INT, which writes a checkpoint) and then --resume",
                    self.root.display(),
                    holder.trim()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                anyhow::bail!("cannot lock {}: {e}", path.display())
            }
        }
        use std::io::Write as _;
        file.set_len(0)
            .and_then(|()| file.write_all(std::process::id().to_string().as_bytes()))
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
        Ok(RunLock { _file: file })
    }

    /// Whether another process holds the run's lock now.
    pub fn is_locked(&self) -> bool {
        std::fs::File::open(self.lock_path())
            .is_ok_and(|f| matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock)))
    }

    /// `run.lock`.
    pub fn lock_path(&self) -> PathBuf {
        self.root.join("run.lock")
    }

    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `config.toml`.
    pub fn config_path(&self) -> PathBuf {
        self.root.join("config.toml")
    }

    /// `metrics/`.
    pub fn metrics_dir(&self) -> PathBuf {
        self.root.join("metrics")
    }

    /// `metrics/<stream>.jsonl`.
    pub fn metrics_path(&self, stream: &str) -> PathBuf {
        self.metrics_dir().join(format!("{stream}.jsonl"))
    }

    /// `tensorboard/`: the event files of [`super::tensorboard`].
    pub fn tensorboard_dir(&self) -> PathBuf {
        self.root.join("tensorboard")
    }

    /// `checkpoints/`.
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join("checkpoints")
    }

    /// `checkpoints/latest.bin`.
    pub fn latest_checkpoint(&self) -> PathBuf {
        self.checkpoints_dir().join("latest.bin")
    }

    /// `checkpoints/policy-<step>.bin`.
    pub fn policy_snapshot(&self, env_step: u64) -> PathBuf {
        self.checkpoints_dir().join(format!("policy-{env_step:09}.bin"))
    }

    /// The newest `checkpoints/policy-<step>.bin` (their zero-padded steps sort as numbers),
    /// if there is one.
    pub fn newest_policy_snapshot(&self) -> Option<PathBuf> {
        let entries = std::fs::read_dir(self.checkpoints_dir()).ok()?;
        (entries.flatten().map(|e| e.path()))
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("policy-")))
            .max()
    }

    /// `logs/`.
    pub fn logs_dir(&self) -> PathBuf {
        self.root.join("logs")
    }

    /// `summary.json`.
    pub fn summary_path(&self) -> PathBuf {
        self.root.join("summary.json")
    }

    /// Writes `summary.json`.
    pub fn write_summary(&self, summary: &Summary) -> anyhow::Result<()> {
        let mut text = serde_json::to_string_pretty(summary)?;
        text.push('\n');
        write_atomically(&self.summary_path(), text.as_bytes())
    }
}

/// Writes `bytes` to `path` through a temporary file that is synced to disk and renamed over
/// it, and then syncs the directory, so that a crash or a SIGKILL at any instant leaves either
/// the old file or the new one, whole, never half of one.
///
/// # Errors
/// If the temporary file cannot be written or synced, or not renamed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write as _;
    let tmp = path.with_extension("tmp");
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        // A full disk leaves a partial temporary file: remove it, keep the old file.
        let _ = std::fs::remove_file(&tmp);
        let full = e.kind() == std::io::ErrorKind::StorageFull;
        let hint = if full { "; free space on its disk and resume (--resume)" } else { "" };
        anyhow::bail!("cannot write {}: {e}{hint}", tmp.display());
    }
    std::fs::rename(&tmp, path)
        .map_err(|e| anyhow::anyhow!("cannot move {} to {}: {e}", tmp.display(), path.display()))?;
    // The rename itself is durable once the directory is.
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| anyhow::anyhow!("cannot sync {}: {e}", dir.display()))
}
