//! TensorBoard event files of a run's metrics streams: `RUN_DIR/tensorboard/`, so that
//! `tensorboard --logdir runs` shows every run.
//!
//! Each process that writes metrics streams writes one event file per segment,
//! `events.out.tfevents.<unix seconds>.<hostname>.<pid>.<process>`, holding every numeric
//! field of every row it writes as the scalar `<stream>/<field>` (nested objects flattened
//! with `/`, arrays as `<field>/<index>`; booleans, nulls and strings skipped) at the row's
//! `env_step` (`env_steps` in `pipeline.jsonl`).
//!
//! The scalars are read back from the JSON line that the stream got, so the event file and the
//! JSONL never disagree. The JSONL streams are the source of truth: whenever a process opens
//! its streams ([`EventFile::for_process`]) it deletes its own old event files and replays its
//! streams' JSONL (as cut back to the checkpoint on `--resume`) into a new one, so a resumed
//! run has neither duplicate nor stale points, and runs made before event files existed get
//! theirs. [`rewrite_run`] does the same for a whole run, for `rewsac tensorboard`.
//!
//! The format: TFRecord framing (`u64` length little-endian, masked CRC-32C of the length, the
//! data, masked CRC-32C of the data) around serialized `tensorflow.Event` protos, whose few
//! fields are written by hand here (no protobuf toolchain at build time).

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use super::run_dir::RunDir;
use super::segments::hostname;
use event::encode_event;
pub use event::{crc32c, masked_crc32c};
use flat_row::FlatRow;

mod event;
mod flat_row;

/// The `file_version` of the first event of every file.
pub const FILE_VERSION: &str = "brain.Event:2";

/// The start of every event file's name (TensorBoard reads only files named so).
pub const FILE_PREFIX: &str = "events.out.tfevents.";

/// The single-process trainer (`rewsac train`) and the streams it writes.
pub const TRAIN_PROCESS: (&str, &[&str]) =
    ("train", &["train", "episodes", "eval", "model", "weights", "probes", "resources"]);

/// The processes of a pipeline run (`rewsac launch`) that write metrics, and their streams.
pub const PIPELINE_PROCESSES: [(&str, &[&str]); 3] = [
    ("learner", &["train", "episodes", "eval", "weights", "probes"]),
    ("model-trainer", &["model"]),
    ("launch", &["pipeline"]),
];

/// Where [`rewrite_run`] puts the streams that no process of the run's kind claims.
pub const OTHER_STREAMS: &str = "tensorboard";

/// An event file shared by the metrics writers of one process.
pub type SharedEventFile = Arc<Mutex<EventFile>>;

/// One event file being written.
#[derive(Debug)]
pub struct EventFile {
    path: PathBuf,
    out: BufWriter<File>,
    /// The serialized event of the row being written (reused).
    event: Vec<u8>,
    /// The numeric fields of the row being written (reused).
    row: FlatRow,
}

impl EventFile {
    /// Creates a new event file of `process` in `dir` (made if need be) and writes its first
    /// event, the file version.
    ///
    /// # Errors
    /// If the directory or the file cannot be made or written (the error names it).
    pub fn create(dir: &Path, process: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| named(dir, "cannot create", e))?;
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let name = format!(
            "{FILE_PREFIX}{secs}.{}.{}.{}",
            hostname(),
            std::process::id(),
            clean_process(process)
        );
        let path = dir.join(name);
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| named(&path, "cannot create", e))?;
        let mut events = Self {
            path,
            out: BufWriter::new(file),
            event: Vec::with_capacity(1024),
            row: FlatRow::default(),
        };
        encode_event(wall_time(), 0, Some(FILE_VERSION), &FlatRow::default(), &mut events.event);
        events.put_event()?;
        events.flush()?;
        Ok(events)
    }

    /// The event file of `process` in `run`, after the streams `streams` were opened (and cut
    /// back to a checkpoint): deletes the process's old event files, creates a new one and
    /// replays the JSONL rows of those streams that exist into it.
    ///
    /// # Errors
    /// If an old file cannot be deleted, a stream cannot be read or the file written (the
    /// error names the file).
    pub fn for_process(run: &RunDir, process: &str, streams: &[&str]) -> std::io::Result<Self> {
        let dir = run.tensorboard_dir();
        remove_process_files(&dir, process)?;
        let mut events = Self::create(&dir, process)?;
        for stream in streams {
            let path = run.metrics_path(stream);
            if path.exists() {
                events.replay(stream, &path)?;
            }
        }
        Ok(events)
    }

    /// [`EventFile::for_process`], shared by the process's writers.
    ///
    /// # Errors
    /// As [`EventFile::for_process`].
    pub fn shared_for_process(
        run: &RunDir,
        process: &str,
        streams: &[&str],
    ) -> std::io::Result<SharedEventFile> {
        Ok(Arc::new(Mutex::new(Self::for_process(run, process, streams)?)))
    }

    /// Writes the scalars of one JSON row of `stream` (a line of its JSONL, without the
    /// newline) as one event at the row's env step, stamped with the time now. A row that is
    /// not a JSON object or has no `env_step` (nor `env_steps`) writes nothing.
    ///
    /// # Errors
    /// If the event cannot be written (the error names the file).
    pub fn write_json_row(&mut self, stream: &str, line: &[u8]) -> std::io::Result<()> {
        self.put_json_row(stream, line)?;
        self.flush()
    }

    /// Like [`EventFile::write_json_row`] but without flushing; false if the row wrote
    /// nothing.
    fn put_json_row(&mut self, stream: &str, line: &[u8]) -> std::io::Result<bool> {
        if !self.row.read(stream, line) {
            return Ok(false);
        }
        let Some(step) = self.row.step() else { return Ok(false) };
        encode_event(wall_time(), step, None, &self.row, &mut self.event);
        self.put_event()?;
        Ok(true)
    }

    /// Writes every row of the JSONL at `path` as stream `stream`; returns how many rows wrote
    /// an event.
    ///
    /// # Errors
    /// If `path` cannot be read or the events written (the error names the file).
    pub fn replay(&mut self, stream: &str, path: &Path) -> std::io::Result<u64> {
        let file = File::open(path).map_err(|e| named(path, "cannot open", e))?;
        let mut reader = BufReader::new(file);
        let (mut line, mut written) = (Vec::new(), 0);
        loop {
            line.clear();
            let n =
                reader.read_until(b'\n', &mut line).map_err(|e| named(path, "cannot read", e))?;
            if n == 0 {
                break;
            }
            let text = line.strip_suffix(b"\n").unwrap_or(&line);
            if !text.is_empty() && self.put_json_row(stream, text)? {
                written += 1;
            }
        }
        self.flush()?;
        Ok(written)
    }

    /// Flushes what is written to the file.
    ///
    /// # Errors
    /// If the file cannot be written (the error names it).
    pub fn flush(&mut self) -> std::io::Result<()> {
        let path = &self.path;
        self.out.flush().map_err(|e| named(path, "cannot write", e))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn put_event(&mut self) -> std::io::Result<()> {
        let len = (self.event.len() as u64).to_le_bytes();
        let mut head = [0; 12];
        head[..8].copy_from_slice(&len);
        head[8..].copy_from_slice(&masked_crc32c(&len).to_le_bytes());
        let tail = masked_crc32c(&self.event).to_le_bytes();
        let path = &self.path;
        (self.out.write_all(&head))
            .and_then(|()| self.out.write_all(&self.event))
            .and_then(|()| self.out.write_all(&tail))
            .map_err(|e| named(path, "cannot write", e))
    }
}

/// Writes one row to a shared event file (for the metrics writers).
pub(crate) fn write_shared(
    events: &SharedEventFile,
    stream: &str,
    line: &[u8],
) -> std::io::Result<()> {
    let mut events = events
        .lock()
        .map_err(|_| std::io::Error::other("an event file's writer panicked while writing"))?;
    events.write_json_row(stream, line)
}

/// The process name of an event file's name
/// (`events.out.tfevents.<seconds>.<host>.<pid>.<process>`), if it is one.
pub fn process_of(file_name: &str) -> Option<&str> {
    let rest = file_name.strip_prefix(FILE_PREFIX)?;
    let (rest, process) = rest.rsplit_once('.')?;
    let (_, pid) = rest.rsplit_once('.')?;
    (!pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())).then_some(process)
}

/// The event files in `dir` (none if it does not exist), sorted by name.
///
/// # Errors
/// If `dir` exists but cannot be read (the error names it).
pub fn event_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(named(dir, "cannot read", e)),
    };
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| named(dir, "cannot read", e))?.path();
        if path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with(FILE_PREFIX)) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Deletes the event files of `process` in `dir`; returns how many there were.
///
/// # Errors
/// If `dir` cannot be read or a file deleted (the error names it).
pub fn remove_process_files(dir: &Path, process: &str) -> std::io::Result<usize> {
    let process = clean_process(process);
    let mut removed = 0;
    for path in event_files(dir)? {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if process_of(name) == Some(process.as_str()) {
            std::fs::remove_file(&path).map_err(|e| named(&path, "cannot delete", e))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// What [`rewrite_run`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rewritten {
    /// The event files written, with the streams and the number of rows of each.
    pub files: Vec<(PathBuf, Vec<(String, u64)>)>,
    /// The old event files deleted.
    pub removed: usize,
}

/// Rewrites the event files of the run in `run` from its JSONL streams (`metrics/*.jsonl`):
/// deletes every event file of the run, then writes one file per process that writes
/// streams — `train` for a single-process run, the pipeline's `learner`, `model-trainer` and
/// `launch` for a pipeline run (one with `metrics/pipeline.jsonl` or checkpoint parts) — and
/// one named [`OTHER_STREAMS`] for any other stream. Call it holding the run's lock.
///
/// # Errors
/// If the run's metrics cannot be read or its event files deleted or written (the error
/// names the file).
pub fn rewrite_run(run: &RunDir) -> std::io::Result<Rewritten> {
    let metrics = run.metrics_dir();
    let mut streams = Vec::new();
    for entry in std::fs::read_dir(&metrics).map_err(|e| named(&metrics, "cannot read", e))? {
        let path = entry.map_err(|e| named(&metrics, "cannot read", e))?.path();
        if path.extension().is_some_and(|x| x == "jsonl")
            && let Some(stem) = path.file_stem().and_then(|s| s.to_str())
        {
            streams.push(stem.to_string());
        }
    }
    streams.sort();
    let pipeline =
        streams.iter().any(|s| s == "pipeline") || run.checkpoints_dir().join("parts").is_dir();
    let processes: &[(&str, &[&str])] =
        if pipeline { &PIPELINE_PROCESSES } else { std::slice::from_ref(&TRAIN_PROCESS) };
    let dir = run.tensorboard_dir();
    let mut removed = 0;
    for path in event_files(&dir)? {
        std::fs::remove_file(&path).map_err(|e| named(&path, "cannot delete", e))?;
        removed += 1;
    }
    let others: Vec<&str> = (streams.iter().map(String::as_str))
        .filter(|s| !processes.iter().any(|(_, of)| of.contains(s)))
        .collect();
    let mut files = Vec::new();
    for (process, of) in processes.iter().copied().chain([(OTHER_STREAMS, &others[..])]) {
        let present: Vec<&str> =
            of.iter().copied().filter(|s| streams.iter().any(|t| t == s)).collect();
        if present.is_empty() {
            continue;
        }
        let mut events = EventFile::create(&dir, process)?;
        let mut counts = Vec::new();
        for stream in present {
            counts.push((stream.to_string(), events.replay(stream, &run.metrics_path(stream))?));
        }
        files.push((events.path().to_path_buf(), counts));
    }
    Ok(Rewritten { files, removed })
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// `name` with `/` and whitespace replaced, fit for a file name.
fn clean(name: &str) -> String {
    name.chars().map(|c| if c == '/' || c.is_whitespace() { '_' } else { c }).collect()
}

/// A process name as the last part of a file name: [`clean`], and no `.` (see [`process_of`]).
fn clean_process(name: &str) -> String {
    clean(name).replace('.', "_")
}

fn named(path: &Path, what: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{what} {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The records of an event file, checked against their CRCs.
    fn records(path: &Path) -> Vec<Vec<u8>> {
        let bytes = std::fs::read(path).unwrap();
        let (mut at, mut out) = (0, Vec::new());
        while at < bytes.len() {
            let len = &bytes[at..at + 8];
            let n = u64::from_le_bytes(len.try_into().unwrap()) as usize;
            let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
            assert_eq!(crc, masked_crc32c(len));
            let data = &bytes[at + 12..at + 12 + n];
            let crc = u32::from_le_bytes(bytes[at + 12 + n..at + 16 + n].try_into().unwrap());
            assert_eq!(crc, masked_crc32c(data));
            out.push(data.to_vec());
            at += 16 + n;
        }
        out
    }

    fn temp_run(name: &str) -> RunDir {
        let root = std::env::temp_dir().join(format!("rewsac-tb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(root.join("metrics")).unwrap();
        RunDir::at(&root)
    }

    #[test]
    fn files_are_framed_and_replaced_per_process() {
        let run = temp_run("framing");
        std::fs::write(
            run.metrics_path("train"),
            "{\"env_step\":1,\"a\":1}\n{\"env_step\":2,\"a\":null}\n{\"env_step\":3,\"a\":3}\n",
        )
        .unwrap();
        let dir = run.tensorboard_dir();
        std::fs::create_dir_all(&dir).unwrap();
        let other = dir.join(format!("{FILE_PREFIX}1.host.name.42.learner"));
        let stale = dir.join(format!("{FILE_PREFIX}1.host.42.train"));
        std::fs::write(&other, b"").unwrap();
        std::fs::write(&stale, b"").unwrap();
        let mut events = EventFile::for_process(&run, "train", &["train", "eval"]).unwrap();
        assert!(other.exists() && !stale.exists(), "only the process's own files go");
        events.write_json_row("train", br#"{"env_step":4,"a":4.5}"#).unwrap();
        let name = events.path().file_name().unwrap().to_str().unwrap().to_string();
        assert_eq!(process_of(&name), Some("train"), "{name}");
        assert!(name.contains(&format!(".{}.train", std::process::id())), "{name}");
        let records = records(events.path());
        // The version, three rows (one has only its step), the row written.
        assert_eq!(records.len(), 5);
        let version = FILE_VERSION.as_bytes();
        assert!(records[0].windows(version.len()).any(|w| w == version));
        let mut row = FlatRow::default();
        row.read("train", br#"{"env_step":4,"a":4.5}"#);
        let mut expected = Vec::new();
        encode_event(0.0, 4, None, &row, &mut expected);
        assert_eq!(records[4][9..], expected[9..], "all but the wall time");
        std::fs::remove_dir_all(run.root()).unwrap();
    }

    #[test]
    fn a_run_is_rewritten_by_its_processes() {
        let run = temp_run("rewrite");
        for stream in ["train", "model", "pipeline", "extra"] {
            std::fs::write(run.metrics_path(stream), "{\"env_step\":1,\"a\":1}\n").unwrap();
        }
        let first = rewrite_run(&run).unwrap();
        assert_eq!(first.removed, 0);
        let processes: Vec<(String, Vec<(String, u64)>)> = (first.files.iter())
            .map(|(p, c)| {
                let name = p.file_name().unwrap().to_str().unwrap();
                (process_of(name).unwrap().to_string(), c.clone())
            })
            .collect();
        let one = |s: &str| vec![(s.to_string(), 1)];
        assert_eq!(
            processes,
            [
                ("learner".to_string(), one("train")),
                ("model-trainer".to_string(), one("model")),
                ("launch".to_string(), one("pipeline")),
                (OTHER_STREAMS.to_string(), one("extra")),
            ]
        );
        let again = rewrite_run(&run).unwrap();
        assert_eq!(again.removed, 4);
        assert_eq!(event_files(&run.tensorboard_dir()).unwrap().len(), 4);
        std::fs::remove_dir_all(run.root()).unwrap();
    }

    #[test]
    fn process_names_are_read_from_file_names() {
        assert_eq!(
            process_of("events.out.tfevents.17.my.host.123.model-trainer"),
            Some("model-trainer")
        );
        assert_eq!(process_of("events.out.tfevents.17.host.123.train"), Some("train"));
        assert_eq!(process_of("events.out.tfevents.17.host.train"), None);
        assert_eq!(process_of("other.17.host.1.train"), None);
    }
}
