//! The flags that choose a run's configuration, shared by `rewsac train` and `rewsac launch`.

use std::path::PathBuf;

use rewsac_common::config::{Algo, Config, ConfigError, Overrides, Preset, resolve};

/// Where a run's configuration comes from.
#[derive(clap::Args, Debug, Clone)]
pub struct ConfigArgs {
    /// Algorithm: sac, pe-sac or rew-pe-sac (default: the preset's).
    #[arg(long)]
    pub algo: Option<Algo>,
    /// Task name, see `rewsac tasks` (default: the preset's).
    #[arg(long)]
    pub task: Option<String>,
    /// Env steps to train for (default: the preset's; with --resume, extends the run).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of every random stream (default: the preset's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Defaults: paper, fast or smoke.
    #[arg(long, default_value = "fast")]
    pub preset: Preset,
    /// A TOML file overriding any subset of the preset's keys.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one key, e.g. `--set sac.lr=1e-3` (repeatable; applied after --config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Where to write the run (default: runs/ALGO-TASK-seedSEED, numbered if taken).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
}

impl ConfigArgs {
    /// The resolved and validated config, with `extra` `key=value` sets applied after the
    /// user's, and the run directory.
    ///
    /// # Errors
    /// The config's: a bad file, key, type or value, named.
    pub fn resolve(&self, extra: &[String]) -> Result<(Config, PathBuf), ConfigError> {
        let overrides = Overrides {
            file: self.config.clone(),
            sets: self.sets.iter().chain(extra).cloned().collect(),
            algo: self.algo,
            task: self.task.clone(),
            seed: self.seed,
            steps: self.steps,
        };
        let config = resolve(self.preset, &overrides)?;
        let dir = self.run_dir.clone().unwrap_or_else(|| default_run_dir(&config));
        Ok((config, dir))
    }
}

impl ConfigArgs {
    /// The flags that make the same choices on another `rewsac` command line, but for
    /// `--algo`, `--steps` and `--run-dir`.
    pub fn forwarded(&self) -> Vec<String> {
        let mut args = vec!["--preset".to_string(), self.preset.name().to_string()];
        if let Some(task) = &self.task {
            args.extend(["--task".into(), task.clone()]);
        }
        if let Some(seed) = self.seed {
            args.extend(["--seed".into(), seed.to_string()]);
        }
        if let Some(file) = &self.config {
            args.extend(["--config".into(), file.display().to_string()]);
        }
        for set in &self.sets {
            args.extend(["--set".into(), set.clone()]);
        }
        args
    }
}

/// `runs/<algo>-<task>-seed<seed>`, with `-2`, `-3`, … if it is taken.
fn default_run_dir(config: &Config) -> PathBuf {
    numbered(&format!(
        "runs/{}-{}-seed{}",
        config.run.algo.name(),
        config.run.task,
        config.run.seed
    ))
}

/// `base`, or `base-2`, `base-3`, … if it is taken.
pub fn numbered(base: &str) -> PathBuf {
    let first = PathBuf::from(base);
    if !first.exists() {
        return first;
    }
    (2..).map(|i| PathBuf::from(format!("{base}-{i}"))).find(|p| !p.exists()).unwrap_or(first)
}
