//! An experiment file (`deploy/experiments/<name>.toml`) and the grid of runs it stands for:
//! algorithm × task × seed × variant, each run resolved and validated before anything starts.

use std::path::{Path, PathBuf};

use anyhow::Context;
use rewsac_common::config::{Algo, Config, Overrides, Preset, load_resolved, resolve};
use rewsac_common::train::RunDir;
use serde::Deserialize;

/// The file's `[experiment]` table: what every run shares.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Common {
    /// The preset under every run (`paper`, `fast`, `smoke`).
    preset: String,
    /// Env steps of every run.
    steps: u64,
    /// A partial config file over the preset, relative to the experiment file.
    config: Option<PathBuf>,
    /// `key=value` sets after the file, for every run.
    #[serde(default)]
    sets: Vec<String>,
    /// Runs at a time, unless `--jobs` says otherwise.
    #[serde(default = "one")]
    jobs: usize,
    /// `train` (one process a run) or `launch` (the pipeline).
    #[serde(default)]
    runner: Runner,
}

fn one() -> usize {
    1
}

/// The file's `[grid]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Grid {
    algos: Vec<String>,
    tasks: Vec<String>,
    seeds: Vec<u64>,
}

/// One `[[variants]]` entry: more sets, for all algorithms or the ones named.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Variant {
    name: String,
    #[serde(default)]
    sets: Vec<String>,
    algos: Option<Vec<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    experiment: Common,
    grid: Grid,
    #[serde(default)]
    variants: Vec<Variant>,
    #[serde(default)]
    slurm: SlurmTable,
}

/// The file's `[slurm]` table: how `rewsac experiment --slurm` submits the grid. Each key is
/// also a flag, which wins over the file.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmTable {
    /// `--partition` (default: the cluster's default partition).
    pub partition: Option<String>,
    /// `--time`, the time limit of each run's job, e.g. `"04:00:00"` (default: the partition's).
    pub time: Option<String>,
    /// Array tasks at a time: the array's `%N` (default: no limit).
    pub concurrency: Option<usize>,
    /// `--cpus-per-task` (default: a `train` run's threads; a `launch` run's processes).
    pub cpus_per_run: Option<usize>,
    /// `--mem` of each run, e.g. `"4G"` (default: the partition's).
    pub mem: Option<String>,
    /// Seconds before the time limit at which a run is sent SIGTERM, checkpoints and requeues
    /// itself (default 120; Slurm may send it up to a minute earlier).
    pub grace_s: Option<u64>,
    /// More `#SBATCH` lines, each given as its option, e.g. `"--account=rl"`.
    #[serde(default)]
    pub extra: Vec<String>,
}

/// How a run is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Runner {
    /// `rewsac train`.
    #[default]
    Train,
    /// `rewsac launch` (its processes take both cores: one job at a time).
    Launch,
}

/// One run of the grid.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// `<algo>-<task>[-<variant>]-seed<seed>`: its directory's name.
    pub name: String,
    /// Its directory.
    pub dir: PathBuf,
    /// The flags after `rewsac train` or `rewsac launch` for a fresh start.
    pub args: Vec<String>,
    /// Its resolved config.
    pub config: Config,
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// It has its summary.
    Finished,
    /// It has a checkpoint to resume from.
    Interrupted,
    /// Nothing of it is kept (a directory without a checkpoint is started again).
    Fresh,
    /// Another process holds its run directory ([`RunDir::lock`]): left alone.
    Elsewhere,
}

/// The runs of an experiment file.
#[derive(Debug)]
pub struct Plan {
    /// The experiment's directory: every run's directory, and `logs/`.
    pub out: PathBuf,
    /// Runs at a time from the file.
    pub jobs: usize,
    /// How runs are trained.
    pub runner: Runner,
    /// Every run, in the file's order: tasks, then algorithms, variants, seeds.
    pub runs: Vec<RunSpec>,
    /// The file's `[slurm]` table.
    pub slurm: SlurmTable,
}

impl Plan {
    /// Reads `file` and resolves every run, its directory under `out` (default:
    /// `runs/experiments/<file stem>`); `threads` replaces `sac.threads` and `model.threads`
    /// in the runs it starts.
    ///
    /// # Errors
    /// If the file cannot be read or parsed, or any run's config is invalid: named.
    pub fn load(file: &Path, out: Option<&Path>, threads: Option<usize>) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read the experiment file {}", file.display()))?;
        let parsed: File = toml::from_str(&text)
            .with_context(|| format!("{} is not an experiment file", file.display()))?;
        let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let out = out.map_or_else(|| Path::new("runs/experiments").join(&stem), Path::to_path_buf);
        let base = file.parent().unwrap_or(Path::new("."));
        let mut parsed = parsed;
        if let Some(n) = threads {
            parsed.experiment.sets.extend(THREAD_KEYS.map(|k| format!("{k}={n}")));
        }
        let runs = expand(&parsed, base, &out)
            .with_context(|| format!("in the experiment file {}", file.display()))?;
        let jobs = parsed.experiment.jobs.max(1);
        let slurm = parsed.slurm.clone();
        Ok(Self { out, jobs, runner: parsed.experiment.runner, runs, slurm })
    }
}

/// One cell of the grid, before its config is resolved.
struct Cell<'a> {
    task: &'a str,
    algo: Algo,
    variant: &'a Variant,
    seed: u64,
    /// `<algo>-<task>[-<variant>]-seed<seed>`.
    name: String,
}

/// The grid's cells in the order they run. Task-major: a task's row of the table is complete
/// before the next task starts.
fn cells<'a>(file: &'a File, default: &'a [Variant; 1]) -> anyhow::Result<Vec<Cell<'a>>> {
    let variants = if file.variants.is_empty() { &default[..] } else { &file.variants[..] };
    let mut cells = Vec::new();
    for task in &file.grid.tasks {
        for algo_name in &file.grid.algos {
            let algo: Algo = algo_name.parse().map_err(|e| anyhow::anyhow!("grid.algos: {e}"))?;
            for variant in variants {
                if variant.algos.as_ref().is_some_and(|a| !a.contains(algo_name)) {
                    continue;
                }
                for &seed in &file.grid.seeds {
                    let suffix = match variant.name.as_str() {
                        "" | "default" => String::new(),
                        v => format!("-{v}"),
                    };
                    let name = format!("{}-{task}{suffix}-seed{seed}", algo.name());
                    cells.push(Cell { task, algo, variant, seed, name });
                }
            }
        }
    }
    if cells.is_empty() {
        anyhow::bail!("the grid has no runs: give grid.algos, grid.tasks and grid.seeds");
    }
    Ok(cells)
}

fn no_variant() -> [Variant; 1] {
    [Variant { name: String::new(), sets: Vec::new(), algos: None }]
}

/// The names of the runs of the experiment file at `path`, in the order they run (nothing is
/// resolved, so a copy whose relative paths no longer reach their files still reads).
///
/// # Errors
/// If the file cannot be read or is not an experiment file.
pub fn run_names(path: &Path) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the experiment file {}", path.display()))?;
    let file: File = toml::from_str(&text)
        .with_context(|| format!("{} is not an experiment file", path.display()))?;
    let default = no_variant();
    Ok(cells(&file, &default)?.into_iter().map(|c| c.name).collect())
}

fn expand(file: &File, base: &Path, out: &Path) -> anyhow::Result<Vec<RunSpec>> {
    let c = &file.experiment;
    let preset: Preset = c.preset.parse().map_err(|e| anyhow::anyhow!("experiment.preset: {e}"))?;
    let config_file = c.config.as_ref().map(|p| base.join(p));
    let default = no_variant();
    let mut runs = Vec::new();
    for Cell { task, algo, variant, seed, name } in cells(file, &default)? {
        let sets: Vec<String> = c.sets.iter().chain(&variant.sets).cloned().collect();
        let overrides = Overrides {
            file: config_file.clone(),
            sets: sets.clone(),
            algo: Some(algo),
            task: Some(task.to_string()),
            seed: Some(seed),
            steps: Some(c.steps),
        };
        let config = resolve(preset, &overrides).with_context(|| format!("run {name}"))?;
        let dir = out.join(&name);
        let mut args = vec!["--preset".into(), c.preset.clone()];
        if let Some(f) = &config_file {
            args.extend(["--config".into(), f.display().to_string()]);
        }
        for s in &sets {
            args.extend(["--set".into(), s.clone()]);
        }
        args.extend([
            "--algo".into(),
            algo.name().into(),
            "--task".into(),
            task.to_string(),
            "--seed".into(),
            seed.to_string(),
            "--steps".into(),
            c.steps.to_string(),
            "--run-dir".into(),
            dir.display().to_string(),
        ]);
        runs.push(RunSpec { name, dir, args, config });
    }
    Ok(runs)
}

impl RunSpec {
    /// Where the run stands, from its directory.
    ///
    /// # Errors
    /// If its directory exists but is not a run directory, or was run with another config
    /// than the file now gives it (the keys that differ are named): nothing there is touched.
    pub fn state(&self) -> anyhow::Result<State> {
        let dir = RunDir::at(&self.dir);
        if !self.dir.exists() {
            return Ok(State::Fresh);
        }
        if dir.is_locked() {
            return Ok(State::Elsewhere);
        }
        if !dir.config_path().exists() {
            // Left by a process that ended before it wrote the config: nothing to keep.
            let only_lock = std::fs::read_dir(&self.dir)
                .with_context(|| format!("cannot read {}", self.dir.display()))?
                .flatten()
                .all(|e| e.path() == dir.lock_path());
            if only_lock {
                return Ok(State::Fresh);
            }
            anyhow::bail!(
                "{} exists but is not a run directory (no config.toml); move it away",
                self.dir.display()
            );
        }
        // A kept run stands in the table for this cell, so it must be this cell's run.
        let kept = load_resolved(&dir.config_path())
            .with_context(|| format!("run {}: its config.toml cannot be read", self.name))?;
        let changed = differing_keys(&kept, &self.config)?;
        if !changed.is_empty() {
            anyhow::bail!(
                "run {} in {} was run with another config than the experiment file gives it ({}); \
                 move the directory away to run it again, or give the file its old values",
                self.name,
                self.dir.display(),
                changed.join(", ")
            );
        }
        if dir.summary_path().exists() {
            return Ok(State::Finished);
        }
        let resumable =
            dir.latest_checkpoint().exists() || dir.checkpoints_dir().join("parts").exists();
        Ok(if resumable { State::Interrupted } else { State::Fresh })
    }
}

/// Keys that set how fast a run goes, not what it computes: two threads give every result
/// bit for bit as one does (tests `two_threads_fit_exactly_what_one_does` and
/// `two_threads_compute_exactly_what_one_does`), so a kept run may differ in them.
const THREAD_KEYS: [&str; 2] = ["sac.threads", "model.threads"];

/// The dotted keys whose values differ between two configs, each as `key: kept → planned`,
/// except [`THREAD_KEYS`].
fn differing_keys(kept: &Config, planned: &Config) -> anyhow::Result<Vec<String>> {
    fn walk(path: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
        match (a, b) {
            (toml::Value::Table(ta), toml::Value::Table(tb)) => {
                let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    match (ta.get(k), tb.get(k)) {
                        (Some(x), Some(y)) => walk(&sub, x, y, out),
                        (x, y) => out.push(format!("{sub}: {x:?} → {y:?}")),
                    }
                }
            }
            _ if a != b && !THREAD_KEYS.contains(&path) => out.push(format!("{path}: {a} → {b}")),
            _ => {}
        }
    }
    let value = |c: &Config| toml::Value::try_from(c).context("cannot write a config as TOML");
    let mut out = Vec::new();
    walk("", &value(kept)?, &value(planned)?, &mut out);
    Ok(out)
}
