//! `metrics/resources.jsonl`: what a run costs as it goes — env steps per second, the share of
//! wall time the ensemble's fits took, CPU time, the process's memory and the checkpoint's size
//! — one row per checkpoint. Wall time is not part of a run's reproducible state, so this
//! stream is not rewound on `--resume` like the others: rows of a segment that died after its
//! last checkpoint stay, and a resumed segment's rows follow them.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::metrics::MetricsWriter;
use super::tensorboard::SharedEventFile;

/// One row of `metrics/resources.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResourceRow {
    /// Env steps taken.
    pub env_step: u64,
    /// Wall-clock seconds of the run so far, over all its segments.
    pub wall_s: f64,
    /// Env steps per second since the previous row of this segment.
    pub env_steps_per_s: f64,
    /// Seconds of ensemble fits since the previous row.
    pub model_fit_s: f64,
    /// `model_fit_s` over the wall time since the previous row.
    pub model_fit_share: f64,
    /// CPU seconds the process used since the previous row, user and system, every thread.
    /// Unlike wall time it does not count while the process is stopped (`SIGSTOP`) or waits
    /// for a core, so it is what a cost prediction is checked against on a shared machine.
    pub cpu_s: f64,
    /// Seconds the checkpoint just written took.
    pub checkpoint_s: f64,
    /// Bytes of that checkpoint.
    pub checkpoint_bytes: u64,
    /// The process's resident memory now (`VmRSS`), bytes.
    pub rss_bytes: u64,
    /// The process's peak resident memory so far (`VmHWM`), bytes.
    pub peak_rss_bytes: u64,
    /// Real transitions in the replay buffer.
    pub replay_size: usize,
}

/// The writer of `metrics/resources.jsonl` and what it measures between rows.
#[derive(Debug)]
pub struct ResourceLog {
    /// Opened at the file's end: the rows of earlier segments stay.
    writer: MetricsWriter,
    since: Instant,
    since_step: u64,
    since_cpu: f64,
    fit_s: f64,
}

impl ResourceLog {
    /// Appends to the stream at `path` from env step `env_step` on.
    ///
    /// # Errors
    /// If the file cannot be opened.
    pub fn open(path: &Path, env_step: u64) -> anyhow::Result<Self> {
        let kept = std::fs::metadata(path).map_or(0, |m| m.len());
        let writer = MetricsWriter::open(path, kept)
            .map_err(|e| anyhow::anyhow!("cannot open {}: {e}", path.display()))?;
        Ok(Self {
            writer,
            since: Instant::now(),
            since_step: env_step,
            since_cpu: cpu_seconds(),
            fit_s: 0.0,
        })
    }

    /// Writes every row from now on to `events` too, as stream `resources`.
    pub fn mirror_to(&mut self, events: SharedEventFile) {
        self.writer.mirror_to(events, "resources");
    }

    /// Counts `seconds` of an ensemble fit.
    pub fn add_fit(&mut self, seconds: f64) {
        self.fit_s += seconds;
    }

    /// Writes the row of the checkpoint at `env_step` that took `checkpoint_s` seconds and
    /// `checkpoint_bytes` bytes, and starts the next interval.
    ///
    /// # Errors
    /// If the row cannot be written.
    pub fn row(
        &mut self,
        env_step: u64,
        wall_s: f64,
        replay_size: usize,
        (checkpoint_s, checkpoint_bytes): (f64, u64),
    ) -> anyhow::Result<()> {
        let secs = self.since.elapsed().as_secs_f64().max(1e-9);
        let (rss_bytes, peak_rss_bytes) = memory();
        let cpu = cpu_seconds();
        let row = ResourceRow {
            env_step,
            wall_s,
            env_steps_per_s: env_step.saturating_sub(self.since_step) as f64 / secs,
            model_fit_s: self.fit_s,
            model_fit_share: self.fit_s / secs,
            cpu_s: (cpu - self.since_cpu).max(0.0),
            checkpoint_s,
            checkpoint_bytes,
            rss_bytes,
            peak_rss_bytes,
            replay_size,
        };
        self.writer.write(&row)?;
        (self.since, self.since_step, self.since_cpu, self.fit_s) =
            (Instant::now(), env_step, cpu, 0.0);
        Ok(())
    }
}

/// CPU seconds this process has used so far, user and system, over all its threads
/// (`getrusage`; 0 if it fails).
pub fn cpu_seconds() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: `getrusage` writes a whole `rusage` through the pointer, which points at one;
    // on failure the zeroed value stays, which is a valid `rusage` too.
    let usage = unsafe {
        if libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) != 0 {
            return 0.0;
        }
        usage.assume_init()
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// `VmRSS` and `VmHWM` of this process in bytes (0 where `/proc` does not tell).
pub fn memory() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map_or(0, |kib| kib * 1024)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Work shows up as CPU time; a wall-clock bound keeps a starved test from hanging.
    #[test]
    fn cpu_time_advances_with_work() {
        let before = cpu_seconds();
        let t = Instant::now();
        let mut x = 1u64;
        while cpu_seconds() - before < 0.2 && t.elapsed().as_secs() < 60 {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        }
        let after = cpu_seconds();
        assert!(before > 0.0 && after - before >= 0.2, "CPU seconds {before} then {after}");
    }

    #[test]
    fn memory_is_read_from_proc() {
        let (rss, peak) = memory();
        assert!(rss > 0 && peak >= rss, "VmRSS {rss}, VmHWM {peak}");
    }

    #[test]
    fn rows_measure_the_interval_since_the_last() {
        let dir = std::env::temp_dir().join(format!("rewsac-resources-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("resources.jsonl");
        let _ = std::fs::remove_file(&path);
        let mut log = ResourceLog::open(&path, 100).unwrap();
        log.add_fit(0.0);
        log.row(600, 12.5, 600, (0.25, 4096)).unwrap();
        log.row(600, 13.0, 600, (0.5, 8192)).unwrap();
        let rows: Vec<serde_json::Value> = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[0]["env_step"].as_u64(), rows[0]["checkpoint_bytes"].as_u64()),
            (Some(600), Some(4096))
        );
        assert!(rows[0]["env_steps_per_s"].as_f64().unwrap() > 0.0);
        assert_eq!(
            rows[1]["env_steps_per_s"].as_f64(),
            Some(0.0),
            "no env step since the last row"
        );
        assert!(rows[1]["peak_rss_bytes"].as_u64().unwrap() > 0);
        assert!(rows.iter().all(|r| r["cpu_s"].as_f64().is_some_and(|s| s >= 0.0)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
