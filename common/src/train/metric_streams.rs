//! The metrics streams a trainer writes (`metrics/<name>.jsonl`), by name: each `None` where
//! another process of a pipeline writes it (the model-trainer writes `model`).

use serde::Serialize;

use super::metrics::MetricsWriter;
use super::run_dir::RunDir;

/// One writer per stream of a run.
pub struct MetricStreams {
    /// `train`: the learner's interval means.
    pub train: Option<MetricsWriter>,
    /// `episodes`: every finished episode.
    pub episodes: Option<MetricsWriter>,
    /// `eval`: every evaluation.
    pub eval: Option<MetricsWriter>,
    /// `model`: every fit of the ensemble.
    pub model: Option<MetricsWriter>,
    /// `weights`: every meta step's weights.
    pub weights: Option<MetricsWriter>,
    /// `probes`: the probe rollouts' weights.
    pub probes: Option<MetricsWriter>,
}

impl MetricStreams {
    /// Every stream's name, in the order of [`MetricStreams::named`].
    pub const NAMES: [&'static str; 6] =
        ["train", "episodes", "eval", "model", "weights", "probes"];

    /// The streams of `dir` named in `open` (the others `None`), each cut to its length in
    /// `keep` (a checkpoint's) or emptied.
    ///
    /// # Errors
    /// If a stream's file cannot be opened.
    pub fn open(dir: &RunDir, keep: &[(String, u64)], open: &[&str]) -> std::io::Result<Self> {
        let stream = |name: &str| -> std::io::Result<Option<MetricsWriter>> {
            if !open.contains(&name) {
                return Ok(None);
            }
            let bytes = keep.iter().find(|(n, _)| n == name).map_or(0, |(_, b)| *b);
            Ok(Some(MetricsWriter::open(&dir.metrics_path(name), bytes)?))
        };
        Ok(Self {
            train: stream("train")?,
            episodes: stream("episodes")?,
            eval: stream("eval")?,
            model: stream("model")?,
            weights: stream("weights")?,
            probes: stream("probes")?,
        })
    }

    /// Every stream with its name.
    pub fn named(&mut self) -> [(&'static str, &mut Option<MetricsWriter>); 6] {
        let [train, episodes, eval, model, weights, probes] = Self::NAMES;
        [
            (train, &mut self.train),
            (episodes, &mut self.episodes),
            (eval, &mut self.eval),
            (model, &mut self.model),
            (weights, &mut self.weights),
            (probes, &mut self.probes),
        ]
    }
}

/// Writes `row` to `stream` if this process writes it.
///
/// # Errors
/// If the row cannot be written.
pub fn write_row<R: Serialize>(stream: &mut Option<MetricsWriter>, row: &R) -> std::io::Result<()> {
    match stream {
        Some(w) => w.write(row),
        None => Ok(()),
    }
}
