//! What can go wrong while loading a configuration. Every message is read by a user at the
//! command line: it names the key, what was found, and what is allowed.

use std::path::PathBuf;

/// A configuration that cannot be loaded or is out of range.
///
/// `origin` fields say where the offending value came from, e.g. ``--set `sac.lr=x` `` or
/// `file my.toml`.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A preset name that is not one of [`Preset::ALL`](super::Preset::ALL).
    #[error("unknown preset `{name}`; presets: {}", super::Preset::names().join(", "))]
    UnknownPreset {
        /// The name given.
        name: String,
    },
    /// An algorithm name that is not one of [`Algo::ALL`](super::Algo::ALL).
    #[error("unknown algorithm `{name}`; algorithms: {}", super::Algo::names().join(", "))]
    UnknownAlgo {
        /// The name given.
        name: String,
    },
    /// A config file that cannot be read.
    #[error("cannot read config file `{}`: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        // Not `source`: the message says it, and a chain printer would say it twice.
        error: std::io::Error,
    },
    /// Text that is not valid TOML.
    #[error("invalid TOML in {origin}: {message}")]
    Syntax {
        /// Where the text came from.
        origin: String,
        /// The TOML parser's message (with line and column).
        message: String,
    },
    /// A `--set` argument without `=` or with an empty key.
    #[error("--set `{arg}` is not of the form key=value (e.g. `--set sac.lr=1e-3`)")]
    SetSyntax {
        /// The argument as given.
        arg: String,
    },
    /// A key (or section) the schema does not have.
    #[error("unknown key `{key}` (in {origin}); {hint}")]
    UnknownKey {
        /// The dotted key, e.g. `sac.lrr`.
        key: String,
        /// Where it came from.
        origin: String,
        /// The keys (or sections) that exist at that level.
        hint: String,
    },
    /// A key missing from a file that must be a full config (`RUN_DIR/config.toml`).
    #[error("missing key `{key}` in {origin}: a resolved config has every key")]
    MissingKey {
        /// The dotted key.
        key: String,
        /// Where it should have been.
        origin: String,
    },
    /// A value of the wrong type (or a negative number for an unsigned key).
    #[error("`{key}` must be {expected}, got {found} (in {origin})")]
    WrongType {
        /// The dotted key, with an index for array elements (`sac.hidden[1]`).
        key: String,
        /// What is allowed, with an example.
        expected: String,
        /// What was found: type and value.
        found: String,
        /// Where it came from.
        origin: String,
    },
    /// A well-typed value outside its allowed range.
    #[error("`{key}` = {value} is out of range: it must be {allowed}")]
    OutOfRange {
        /// The dotted key.
        key: String,
        /// The value found.
        value: String,
        /// The allowed range.
        allowed: String,
    },
    /// A `run.task` that is not a registered task.
    #[error("unknown task `{task}` for `run.task`; tasks: {}", valid.join(", "))]
    UnknownTask {
        /// The name given.
        task: String,
        /// The registered names ([`crate::env::task_names`]).
        valid: Vec<&'static str>,
    },
    /// A checked table that serde still rejects, or a validated config it cannot write: a bug
    /// in the checks, reported rather than hidden.
    #[error("invalid config ({origin}): {message}")]
    Schema {
        /// Where the table came from, or what was being written.
        origin: String,
        /// serde's message.
        message: String,
    },
}
