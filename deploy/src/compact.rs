//! `rewsac compact [--every N] RUN_OR_EXPERIMENT_DIR...`: thins the per-iteration stream of
//! finished runs (`metrics/weights.jsonl`, one row per env step) to the rows of every N-th env
//! step, plus its first and last rows, so that runs kept in git stay small. Every other stream
//! is a row per episode, evaluation, fit or thousand steps, and is kept whole.
//!
//! `metrics/compacted.json` records, per stream, the step `every`, the stream's rows before
//! the first compaction and the rows kept, so a reader knows the stream is a sample. Compacting
//! again with the same `--every` changes nothing; with a multiple of it, thins further.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rewsac_common::train::{RunDir, write_atomically};
use serde::{Deserialize, Serialize};

use crate::run_dirs::{self, Held};

/// The streams written once per env step.
const PER_ITERATION: [&str; 1] = ["weights"];

/// Arguments of `rewsac compact`.
#[derive(clap::Args)]
pub struct Args {
    /// Run directories, or directories holding runs at any depth (an experiment's `--out`).
    #[arg(required = true, value_name = "RUN_OR_EXPERIMENT_DIR")]
    dirs: Vec<PathBuf>,
    /// Keep the rows of every N-th env step (and each stream's first and last row).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(2..))]
    every: u64,
}

/// What `metrics/compacted.json` says of one stream.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Record {
    /// Rows of every `every`-th env step were kept.
    every: u64,
    /// The stream's rows before it was first compacted.
    rows: usize,
    /// Rows kept.
    kept: usize,
}

/// Compacts the per-iteration streams of every finished run under the given directories.
///
/// # Errors
/// If a directory holds no run, a stream has a row that is not JSON, `--every` is not a
/// multiple of an earlier compaction's, or a file cannot be read or written.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let runs = run_dirs::find_all(&args.dirs)?;
    let mut skipped = 0;
    for root in &runs {
        let run = RunDir::at(root);
        if !run.summary_path().exists() {
            eprintln!(
                "rewsac compact: skipping {}: not finished (no summary.json), and a resume appends to its streams",
                root.display()
            );
            skipped += 1;
            continue;
        }
        let _lock = match run_dirs::hold(&run)? {
            Held::Free(lock) => lock,
            Held::Busy(e) => {
                eprintln!("rewsac compact: skipping {}: {e:#}", root.display());
                skipped += 1;
                continue;
            }
        };
        for (stream, record) in compact_run(&run, args.every)? {
            eprintln!(
                "rewsac compact: {}: {stream} {} -> {} rows (one every {} env steps)",
                root.display(),
                record.rows,
                record.kept,
                record.every
            );
        }
    }
    eprintln!("rewsac compact: {} run(s) compacted, {skipped} skipped", runs.len() - skipped);
    Ok(())
}

/// Compacts `run`'s per-iteration streams to every `every`-th env step and updates its
/// `metrics/compacted.json`; returns each compacted stream's record.
fn compact_run(run: &RunDir, every: u64) -> anyhow::Result<Vec<(&'static str, Record)>> {
    let record_path = run.metrics_dir().join("compacted.json");
    let mut records: BTreeMap<String, Record> = match std::fs::read_to_string(&record_path) {
        Ok(text) => serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!("{} is not a compaction record: {e}", record_path.display())
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
        Err(e) => anyhow::bail!("cannot read {}: {e}", record_path.display()),
    };
    let mut done = Vec::new();
    for stream in PER_ITERATION {
        let path = run.metrics_path(stream);
        if !path.exists() {
            continue;
        }
        let earlier = records.get(stream).copied();
        if let Some(r) = earlier.filter(|r| !every.is_multiple_of(r.every)) {
            anyhow::bail!(
                "{} was compacted to one row every {} env steps; --every {every} is not a multiple \
                 of it and the rows it needs are gone: use a multiple of {}",
                path.display(),
                r.every,
                r.every
            );
        }
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        if lines.is_empty() {
            continue;
        }
        let kept = thin(&lines, every, &path)?;
        if kept.len() < lines.len() {
            let mut out = kept.join("\n");
            out.push('\n');
            write_atomically(&path, out.as_bytes())?;
        }
        // The stream is written before its record: after a crash between the two, compacting
        // again keeps the same rows, and only the record's count of the original rows is lost.
        let record =
            Record { every, rows: earlier.map_or(lines.len(), |r| r.rows), kept: kept.len() };
        records.insert(stream.to_string(), record);
        done.push((stream, record));
    }
    if !done.is_empty() {
        let mut text = serde_json::to_string_pretty(&records)?;
        text.push('\n');
        write_atomically(&record_path, text.as_bytes())?;
    }
    Ok(done)
}

/// The lines of every `every`-th env step, with the first and the last line.
fn thin<'a>(lines: &[&'a str], every: u64, path: &Path) -> anyhow::Result<Vec<&'a str>> {
    let mut kept = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let row: serde_json::Value = serde_json::from_str(line).map_err(|e| {
            anyhow::anyhow!("{} line {} is not JSON ({e}); fix or remove it", path.display(), i + 1)
        })?;
        let on_grid = row["env_step"].as_u64().is_none_or(|s| s.is_multiple_of(every));
        if on_grid || i == 0 || i + 1 == lines.len() {
            kept.push(*line);
        }
    }
    Ok(kept)
}
