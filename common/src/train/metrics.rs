//! Append-only JSON-lines metric streams that a checkpoint can rewind.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::tensorboard::{SharedEventFile, write_shared};

/// One `metrics/<stream>.jsonl` file: a JSON object per line, each also written to the
/// process's TensorBoard event file once [`MetricsWriter::mirror_to`] names one.
///
/// The byte length at a checkpoint is stored in the checkpoint; resuming truncates the file to
/// it, so rows written after the checkpoint by a run that then died are not duplicated.
#[derive(Debug)]
pub struct MetricsWriter {
    path: PathBuf,
    out: BufWriter<File>,
    bytes: u64,
    /// The row being written (reused).
    line: Vec<u8>,
    /// The event file that gets every row too, and the stream's name there.
    events: Option<(SharedEventFile, String)>,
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
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            bytes: keep_bytes,
            line: Vec::new(),
            events: None,
        })
    }

    /// Writes every row from now on to `events` too, as stream `stream` (the rows already in
    /// the file are the caller's to replay: [`super::tensorboard::EventFile::for_process`]).
    pub fn mirror_to(&mut self, events: SharedEventFile, stream: &str) {
        self.events = Some((events, stream.to_string()));
    }

    /// Appends one row and flushes it, so `tail -f` shows a running job's rows as they come
    /// (rows are rare: one per episode, evaluation, log interval or iteration); then writes
    /// the same JSON line to the event file, if there is one.
    ///
    /// # Errors
    /// If either file cannot be written (the error names it).
    pub fn write<R: Serialize>(&mut self, row: &R) -> std::io::Result<()> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, row).map_err(std::io::Error::other)?;
        self.line.push(b'\n');
        let path = &self.path;
        let named =
            |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        self.out.write_all(&self.line).map_err(named)?;
        self.out.flush().map_err(named)?;
        self.bytes += self.line.len() as u64;
        if let Some((events, stream)) = &self.events {
            write_shared(events, stream, &self.line[..self.line.len() - 1])?;
        }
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
