//! Append-only JSON-lines metric streams that a checkpoint can rewind.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

/// One `metrics/<stream>.jsonl` file: a JSON object per line.
///
/// The byte length at a checkpoint is stored in the checkpoint; resuming truncates the file to
/// it, so rows written after the checkpoint by a run that then died are not duplicated.
#[derive(Debug)]
pub struct MetricsWriter {
    path: PathBuf,
    out: BufWriter<File>,
    bytes: u64,
}

impl MetricsWriter {
    /// Opens `path` for appending after truncating it to `keep_bytes` (0: start empty).
    pub fn open(path: &Path, keep_bytes: u64) -> std::io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let len = file.metadata()?.len();
        if keep_bytes > len {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{} has {len} bytes but the checkpoint recorded {keep_bytes}: the metrics do not belong to this checkpoint",
                    path.display()
                ),
            ));
        }
        file.set_len(keep_bytes)?;
        Ok(Self { path: path.to_path_buf(), out: BufWriter::new(file), bytes: keep_bytes })
    }

    /// Appends one row and flushes it, so `tail -f` shows a running job's rows as they come
    /// (rows are rare: one per episode, evaluation or log interval).
    pub fn write<R: Serialize>(&mut self, row: &R) -> std::io::Result<()> {
        let mut line = serde_json::to_vec(row).map_err(std::io::Error::other)?;
        line.push(b'\n');
        self.out.write_all(&line)?;
        self.out.flush()?;
        self.bytes += line.len() as u64;
        Ok(())
    }

    /// Flushes to the file; returns the byte length written so far (what a checkpoint stores).
    pub fn flush(&mut self) -> std::io::Result<u64> {
        self.out.flush()?;
        Ok(self.bytes)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
