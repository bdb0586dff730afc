//! What a launch shows and records while it runs: one status line (redrawn on a terminal,
//! every 10 s otherwise) and a row of `metrics/pipeline.jsonl` every 5 s with every process's
//! state, progress, staleness and CPU use.

use std::collections::VecDeque;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use rewsac_common::config::Config;
use rewsac_common::pipeline::control::{Heartbeat, ProcessState};
use rewsac_common::train::tensorboard::{EventFile, PIPELINE_PROCESSES};
use rewsac_common::train::{MetricsWriter, RunDir};
use serde::Serialize;

use super::processes::cpu_seconds;

/// A child as a status row sees it: name, pid, newest heartbeat, alive.
pub type Row<'a> = (&'a str, u32, Option<&'a Heartbeat>, bool);

/// One process in a `pipeline.jsonl` row.
#[derive(Serialize)]
struct ProcessRow<'a> {
    process: &'a str,
    alive: bool,
    state: Option<ProcessState>,
    iterations: u64,
    env_steps: u64,
    updates: u64,
    max_staleness: u64,
    /// CPU use since the previous row, in % of one core.
    cpu_percent: Option<f64>,
    /// Its time in the transport so far: sending, receiving, waiting for a frame, blocked on
    /// a full subscriber buffer.
    ipc: Option<rewsac_common::ipc::IpcTimes>,
}

#[derive(Serialize)]
struct PipelineRow<'a> {
    wall_s: f64,
    env_steps: u64,
    env_steps_per_s: f64,
    updates_per_s: f64,
    processes: Vec<ProcessRow<'a>>,
}

/// The status line and the pipeline metrics.
pub struct Status {
    total_steps: u64,
    terminal: bool,
    writer: MetricsWriter,
    last_line: Instant,
    last_row: Instant,
    /// Env steps and updates of the learner at the last row, and when.
    last_progress: (u64, u64, Instant),
    /// CPU seconds of each process at the last row.
    last_cpu: Vec<(u32, f64)>,
    rates: (f64, f64),
    /// The learner's env steps at each of the last [`ETA_WINDOW`] rows, for the ETA.
    recent: VecDeque<(u64, Instant)>,
}

/// Rows (one every 5 s) over which the ETA's rate is measured: ten minutes, which spans
/// several of a model-based run's refits, so the estimate does not jump with each one.
const ETA_WINDOW: usize = 120;

impl Status {
    /// For `config`'s run in `run_dir`.
    ///
    /// # Errors
    /// If `metrics/pipeline.jsonl` cannot be opened.
    pub fn new(config: &Config, run_dir: &RunDir) -> anyhow::Result<Self> {
        let now = Instant::now();
        let path = run_dir.metrics_path("pipeline");
        // A resumed run goes on writing after the rows it has.
        let mut writer =
            MetricsWriter::open(&path, std::fs::metadata(&path).map_or(0, |m| m.len()))?;
        // Its event file: the rows kept, then every new one.
        let (process, streams) = PIPELINE_PROCESSES[2];
        writer.mirror_to(EventFile::shared_for_process(run_dir, process, streams)?, "pipeline");
        Ok(Self {
            total_steps: config.run.steps,
            terminal: std::io::stderr().is_terminal(),
            writer,
            last_line: now,
            last_row: now,
            last_progress: (0, 0, now),
            last_cpu: Vec::new(),
            rates: (0.0, 0.0),
            recent: VecDeque::with_capacity(ETA_WINDOW + 1),
        })
    }

    /// Redraws the line and writes a metrics row when due (or `now`).
    ///
    /// # Errors
    /// If the metrics row cannot be written.
    pub fn tick(&mut self, rows: &[Row<'_>], started: Instant, now: bool) -> std::io::Result<()> {
        let learner = rows.iter().find(|r| r.0 == "learner").and_then(|r| r.2);
        let (env_steps, updates) = learner.map_or((0, 0), |b| (b.env_steps, b.updates));
        if now || self.last_row.elapsed() >= Duration::from_secs(5) {
            let (steps0, updates0, at) = self.last_progress;
            let secs = at.elapsed().as_secs_f64().max(1e-9);
            self.rates = (
                (env_steps - steps0.min(env_steps)) as f64 / secs,
                (updates - updates0.min(updates)) as f64 / secs,
            );
            self.last_progress = (env_steps, updates, Instant::now());
            if updates0 == 0 && updates > 0 {
                // The random start steps run far faster than learning: the ETA's rate starts
                // again with the first update.
                self.recent.clear();
            }
            self.recent.push_back((env_steps, Instant::now()));
            if self.recent.len() > ETA_WINDOW {
                self.recent.pop_front();
            }
            let processes = rows.iter().map(|&(name, pid, beat, alive)| {
                let cpu = cpu_seconds(pid);
                let before = self.last_cpu.iter().find(|(p, _)| *p == pid).map(|&(_, c)| c);
                let cpu_percent = cpu.zip(before).map(|(now, then)| 100.0 * (now - then) / secs);
                ProcessRow {
                    process: name,
                    alive,
                    state: beat.map(|b| b.state),
                    iterations: beat.map_or(0, |b| b.iterations),
                    env_steps: beat.map_or(0, |b| b.env_steps),
                    updates: beat.map_or(0, |b| b.updates),
                    max_staleness: beat.map_or(0, |b| b.max_staleness),
                    cpu_percent,
                    ipc: beat.map(|b| b.ipc),
                }
            });
            let processes: Vec<ProcessRow<'_>> = processes.collect();
            self.last_cpu = rows
                .iter()
                .filter_map(|&(_, pid, _, _)| cpu_seconds(pid).map(|c| (pid, c)))
                .collect();
            let row = PipelineRow {
                wall_s: started.elapsed().as_secs_f64(),
                env_steps,
                env_steps_per_s: self.rates.0,
                updates_per_s: self.rates.1,
                processes,
            };
            self.writer.write(&row)?;
            self.writer.flush()?;
            self.last_row = Instant::now();
        }
        let every =
            if self.terminal { Duration::from_millis(500) } else { Duration::from_secs(10) };
        if self.last_line.elapsed() >= every {
            self.last_line = Instant::now();
            self.print(rows, env_steps, learner);
        }
        Ok(())
    }

    fn print(&self, rows: &[Row<'_>], env_steps: u64, learner: Option<&Heartbeat>) {
        let ret = learner.and_then(|b| b.last_return).map_or("-".into(), |r| format!("{r:.1}"));
        let staleness = rows.iter().filter_map(|r| r.2).map(|b| b.max_staleness).max().unwrap_or(0);
        let alive: Vec<String> =
            rows.iter().map(|r| format!("{}{}", r.0, if r.3 { "" } else { " (exited)" })).collect();
        let line = format!(
            "step {env_steps}/{}  return {ret}  {:.1} env steps/s  {:.0} updates/s  ETA {}  staleness {staleness}  alive: {}",
            self.total_steps,
            self.rates.0,
            self.rates.1,
            self.eta(env_steps),
            alive.join(" ")
        );
        let mut err = std::io::stderr();
        let _ =
            if self.terminal { write!(err, "\r\x1b[2K{line}") } else { writeln!(err, "{line}") };
    }

    /// Seconds left at the rate of the last [`ETA_WINDOW`] rows.
    fn eta(&self, env_steps: u64) -> String {
        eta(&self.recent, self.total_steps.saturating_sub(env_steps))
    }
}

/// Seconds `left` env steps take at the rate between the first and last of `recent` samples
/// (env steps, when), or `-` while there is no progress to measure.
fn eta(recent: &VecDeque<(u64, Instant)>, left: u64) -> String {
    let (Some(&(first, then)), Some(&(last, now))) = (recent.front(), recent.back()) else {
        return "-".into();
    };
    let rate = last.saturating_sub(first) as f64 / now.duration_since(then).as_secs_f64();
    if !rate.is_finite() || rate <= 0.0 {
        return "-".into();
    }
    format!("{:.0} s", left as f64 / rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_is_the_steps_left_at_the_windows_rate() {
        let now = Instant::now();
        let then = now.checked_sub(Duration::from_secs(100)).unwrap_or(now);
        let mut recent = VecDeque::from([(1000, then)]);
        assert_eq!(eta(&recent, 500), "-", "one sample has no rate");
        recent.push_back((1500, now));
        if now > then {
            assert_eq!(eta(&recent, 2000), "400 s", "5 env steps/s, 2000 left");
        }
        recent.push_back((1500, now));
        recent.pop_front();
        assert_eq!(eta(&recent, 2000), "-", "no progress over the window");
    }
}
