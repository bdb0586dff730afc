//! The run configuration: the schema ([`Config`]) and how `rewsac train` resolves it.
//!
//! A config is resolved in layers, each overriding the one before ([`resolve`]):
//!
//! 1. a [`Preset`], `deploy/configs/{paper,fast,smoke}.toml` embedded in the binary, which has
//!    every key;
//! 2. an optional user file ([`Overrides::file`], `--config FILE`) with any subset of keys;
//! 3. `--set key=value` arguments ([`Overrides::sets`]) in order: a dotted key and a TOML value
//!    (`sac.lr=1e-3`, `sac.hidden=[64,64]`); text that is not a TOML value is a string
//!    (`run.task=Hopper-v5`);
//! 4. the values the CLI passes explicitly ([`Overrides::algo`], `task`, `seed`, `steps`).
//!
//! The keys and types of every layer are checked against the preset before serde sees them, so
//! an error names the dotted key, the layer, and what is allowed; an integer is accepted where
//! a number is expected. The result is range-checked by [`Config::validate`].
//! [`Config::to_toml`] writes the resolved config to `RUN_DIR/config.toml`, and
//! [`load_resolved`] reads it back with the same checks, every key required.
//!
//! ```
//! use rewsac_common::config::{Overrides, Preset, resolve};
//! let sets = vec!["sac.lr=1e-3".to_string(), "run.task=Hopper-v5".to_string()];
//! let overrides = Overrides { sets, seed: Some(7), ..Overrides::default() };
//! let config = resolve(Preset::Smoke, &overrides)?;
//! assert_eq!((config.sac.lr, config.run.task.as_str(), config.run.seed), (1e-3, "Hopper-v5", 7));
//! # Ok::<(), rewsac_common::config::ConfigError>(())
//! ```

mod error;
mod load;
mod schema;

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

pub use error::ConfigError;
pub use load::{load_resolved, resolve};
pub use schema::*;

/// The preset table whose sections PE-SAC and ReW-PE-SAC get over the preset's own values
/// (`[model-based.sac]` in `fast.toml`): the model-based algorithms' defaults where they differ
/// from SAC's. A `--config` file and `--set` still override them.
pub const MODEL_BASED: &str = "model-based";

/// A named set of defaults: `deploy/configs/<name>.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Preset {
    /// The paper's settings (docs/design.md §5).
    Paper,
    /// Sized for a 2-core machine; the default.
    #[default]
    Fast,
    /// Seconds, for tests.
    Smoke,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 3] = [Preset::Paper, Preset::Fast, Preset::Smoke];

    /// The name used on the command line (`--preset fast`).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Fast => "fast",
            Preset::Smoke => "smoke",
        }
    }

    /// The names of [`Preset::ALL`].
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|p| p.name()).collect()
    }

    /// The preset's TOML text, as in `deploy/configs/`.
    pub fn toml(self) -> &'static str {
        match self {
            Preset::Paper => include_str!("../../../deploy/configs/paper.toml"),
            Preset::Fast => include_str!("../../../deploy/configs/fast.toml"),
            Preset::Smoke => include_str!("../../../deploy/configs/smoke.toml"),
        }
    }

    /// The preset as a table, without its [`MODEL_BASED`] overlay. It has every key, so it is
    /// also the schema the layers above it are checked against.
    fn table(self) -> Result<toml::Table, ConfigError> {
        Ok(self.tables()?.0)
    }

    /// The preset's table and its [`MODEL_BASED`] overlay (empty when it has none).
    fn tables(self) -> Result<(toml::Table, toml::Table), ConfigError> {
        let mut table = load::parse_text(self.toml(), &self.origin())?;
        let overlay = match table.remove(MODEL_BASED) {
            Some(toml::Value::Table(overlay)) => overlay,
            Some(_) => {
                return Err(ConfigError::Schema {
                    origin: self.origin(),
                    message: format!("`{MODEL_BASED}` must be a table of sections"),
                });
            }
            None => toml::Table::new(),
        };
        Ok((table, overlay))
    }

    fn origin(self) -> String {
        format!("preset `{}`", self.name())
    }
}

impl FromStr for Preset {
    type Err = ConfigError;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| ConfigError::UnknownPreset { name: name.to_string() })
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Algo {
    /// Every algorithm.
    pub const ALL: [Algo; 3] = [Algo::Sac, Algo::PeSac, Algo::RewPeSac];

    /// The names of [`Algo::ALL`].
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|a| a.name()).collect()
    }
}

impl FromStr for Algo {
    type Err = ConfigError;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| ConfigError::UnknownAlgo { name: name.to_string() })
    }
}

/// Everything `rewsac train` layers over a preset; the default overrides nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// A partial config file (`--config FILE`).
    pub file: Option<PathBuf>,
    /// `key=value` arguments (`--set`), applied in order after the file.
    pub sets: Vec<String>,
    /// `run.algo`, applied last.
    pub algo: Option<Algo>,
    /// `run.task`, applied last.
    pub task: Option<String>,
    /// `run.seed`, applied last.
    pub seed: Option<u64>,
    /// `run.steps`, applied last.
    pub steps: Option<u64>,
}

impl Overrides {
    fn apply_explicit(&self, run: &mut RunConfig) {
        if let Some(algo) = self.algo {
            run.algo = algo;
        }
        if let Some(task) = &self.task {
            run.task.clone_from(task);
        }
        if let Some(seed) = self.seed {
            run.seed = seed;
        }
        if let Some(steps) = self.steps {
            run.steps = steps;
        }
    }
}

impl Config {
    /// The whole config as TOML, for `RUN_DIR/config.toml`; [`load_resolved`] reads it back
    /// equal.
    ///
    /// # Errors
    /// What [`Config::validate`] rejects: an invalid config is not worth writing, and a `u64`
    /// above TOML's largest integer could not be written.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        self.validate()?;
        toml::to_string(self).map_err(|e| ConfigError::Schema {
            origin: "writing the config as TOML".to_string(),
            message: e.to_string(),
        })
    }

    /// Checks every value's range and that `run.task` is a registered task.
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] naming the key, the value and the allowed range;
    /// [`ConfigError::UnknownTask`] listing the tasks.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let Config { run, sac, replay, model, imagine, reweight, eval, checkpoint, log, pipeline } =
            self;
        let tasks = crate::env::task_names();
        if !tasks.contains(&run.task.as_str()) {
            return Err(ConfigError::UnknownTask { task: run.task.clone(), valid: tasks });
        }
        positive("run.steps", run.steps)?;
        fits_toml("run.seed", run.seed)?;
        if sac.hidden.is_empty() {
            return Err(out_of_range("sac.hidden", "[]", "a non-empty array of widths > 0"));
        }
        for (i, &width) in sac.hidden.iter().enumerate() {
            positive(&format!("sac.hidden[{i}]"), width as u64)?;
        }
        positive("sac.batch_size", sac.batch_size as u64)?;
        fits_toml("sac.random_steps", sac.random_steps)?;
        positive("sac.updates_per_step", sac.updates_per_step as u64)?;
        let eps = sac.squash_epsilon;
        float_in("sac.squash_epsilon", eps, "finite and ≥ 0", |x| x.is_finite() && x >= 0.0)?;
        if !(1..=2).contains(&sac.threads) {
            return Err(out_of_range("sac.threads", sac.threads, "1 or 2"));
        }
        positive("replay.capacity", replay.capacity as u64)?;
        positive("eval.every", eval.every)?;
        positive("eval.episodes", eval.episodes as u64)?;
        positive("checkpoint.every", checkpoint.every)?;
        positive("log.train_every", log.train_every)?;
        float_in("sac.lr", sac.lr, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
        float_in("sac.gamma", sac.gamma, "in (0, 1]", |x| x > 0.0 && x <= 1.0)?;
        float_in("sac.tau", sac.tau, "in (0, 1]", |x| x > 0.0 && x <= 1.0)?;
        float_in("sac.init_alpha", sac.init_alpha, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
        float_in("sac.target_entropy_scale", sac.target_entropy_scale, "finite", f64::is_finite)?;
        validate_model(model)?;
        validate_imagine(imagine)?;
        validate_reweight(reweight)?;
        validate_pipeline(pipeline)?;
        if sac.batch_size > replay.capacity {
            let allowed = format!("≤ `replay.capacity` ({})", replay.capacity);
            return Err(out_of_range("sac.batch_size", sac.batch_size, &allowed));
        }
        Ok(())
    }
}

fn validate_pipeline(pipeline: &PipelineConfig) -> Result<(), ConfigError> {
    if !(1..=64).contains(&pipeline.actors) {
        return Err(out_of_range("pipeline.actors", pipeline.actors, "1 to 64"));
    }
    positive("pipeline.steps_per_actor", pipeline.steps_per_actor)?;
    fits_toml("pipeline.max_staleness", pipeline.max_staleness)?;
    if pipeline.mode == PipelineMode::Sync && pipeline.max_staleness != 0 {
        return Err(out_of_range(
            "pipeline.max_staleness",
            pipeline.max_staleness,
            "0 in `sync` mode (set `pipeline.mode = \"async\"` for stale inputs)",
        ));
    }
    let deadline = pipeline.deadline_s;
    float_in("pipeline.deadline_s", deadline, "finite and > 0", |x| x.is_finite() && x > 0.0)
}

fn validate_model(model: &ModelConfig) -> Result<(), ConfigError> {
    positive("model.members", model.members as u64)?;
    if model.elites == 0 || model.elites > model.members {
        let allowed = format!("in 1..={} (`model.members`)", model.members);
        return Err(out_of_range("model.elites", model.elites, &allowed));
    }
    if model.hidden.is_empty() {
        return Err(out_of_range("model.hidden", "[]", "a non-empty array of widths > 0"));
    }
    for (i, &width) in model.hidden.iter().enumerate() {
        positive(&format!("model.hidden[{i}]"), width as u64)?;
    }
    if model.weight_decay.len() != model.hidden.len() + 1 {
        let allowed = format!("{} values, one per linear layer", model.hidden.len() + 1);
        return Err(out_of_range(
            "model.weight_decay",
            format!("{:?}", model.weight_decay),
            &allowed,
        ));
    }
    for (i, &wd) in model.weight_decay.iter().enumerate() {
        let key = format!("model.weight_decay[{i}]");
        float_in(&key, wd, "finite and ≥ 0", |x| x.is_finite() && x >= 0.0)?;
    }
    float_in("model.lr", model.lr, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
    positive("model.batch_size", model.batch_size as u64)?;
    float_in("model.holdout_ratio", model.holdout_ratio, "in [0, 1)", |x| (0.0..1.0).contains(&x))?;
    fits_toml("model.max_holdout", model.max_holdout as u64)?;
    positive("model.patience", model.patience as u64)?;
    float_in("model.improvement", model.improvement, "finite and ≥ 0", |x| {
        x.is_finite() && x >= 0.0
    })?;
    positive("model.max_epochs", model.max_epochs as u64)?;
    float_in("model.bound_penalty", model.bound_penalty, "finite and ≥ 0", |x| {
        x.is_finite() && x >= 0.0
    })?;
    positive("model.train_every", model.train_every)?;
    if !(1..=2).contains(&model.threads) {
        return Err(out_of_range("model.threads", model.threads, "1 or 2"));
    }
    Ok(())
}

fn validate_imagine(imagine: &ImagineConfig) -> Result<(), ConfigError> {
    positive("imagine.samples_per_member", imagine.samples_per_member as u64)?;
    positive("imagine.horizon", imagine.horizon as u64)?;
    positive("imagine.rollouts", imagine.rollouts as u64)?;
    let t = imagine.explore_temperature;
    float_in("imagine.explore_temperature", t, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
    positive("imagine.retain", imagine.retain as u64)?;
    fits_toml("imagine.updates_per_step", imagine.updates_per_step as u64)?;
    fits_toml("imagine.real_updates_per_step", imagine.real_updates_per_step as u64)
}

fn validate_reweight(reweight: &ReweightConfig) -> Result<(), ConfigError> {
    positive("reweight.gru_hidden", reweight.gru_hidden as u64)?;
    let bias = reweight.last_bias;
    float_in("reweight.last_bias", bias, "finite", f64::is_finite)?;
    float_in("reweight.lr", reweight.lr, "finite and ≥ 0", |x| x.is_finite() && x >= 0.0)?;
    let mu = reweight.inner_lr;
    float_in("reweight.inner_lr", mu, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
    positive("reweight.meta_rollouts", reweight.meta_rollouts as u64)?;
    positive("reweight.meta_batch", reweight.meta_batch as u64)?;
    positive("reweight.meta_every", reweight.meta_every)?;
    for (i, &t) in reweight.probe_temperatures.iter().enumerate() {
        let key = format!("reweight.probe_temperatures[{i}]");
        float_in(&key, t, "finite and > 0", |x| x.is_finite() && x > 0.0)?;
    }
    positive("reweight.probe_rollouts", reweight.probe_rollouts as u64)?;
    positive("reweight.probe_every", reweight.probe_every)
}

fn out_of_range(key: &str, value: impl fmt::Display, allowed: &str) -> ConfigError {
    ConfigError::OutOfRange {
        key: key.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

/// A size or period: zero would mean an empty network, buffer or a division by zero.
fn positive(key: &str, value: u64) -> Result<(), ConfigError> {
    if value == 0 {
        return Err(out_of_range(key, value, "> 0"));
    }
    fits_toml(key, value)
}

/// TOML integers are `i64`: a larger `u64` (possible from the CLI) could not be written to
/// `RUN_DIR/config.toml`.
fn fits_toml(key: &str, value: u64) -> Result<(), ConfigError> {
    if i64::try_from(value).is_err() {
        return Err(out_of_range(key, value, &format!("≤ {} (TOML's largest integer)", i64::MAX)));
    }
    Ok(())
}

fn float_in(
    key: &str,
    value: f64,
    allowed: &str,
    ok: impl Fn(f64) -> bool,
) -> Result<(), ConfigError> {
    if ok(value) { Ok(()) } else { Err(out_of_range(key, value, allowed)) }
}
