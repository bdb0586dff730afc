//! `rewsac eval`: deterministic episodes of a run's policy (its latest checkpoint or a policy
//! snapshot).

use std::path::PathBuf;

use anyhow::Context;
use rewsac_common::algo::sac::Sac;
use rewsac_common::config::load_resolved;
use rewsac_common::env::make_task;
use rewsac_common::nn::snapshot;
use rewsac_common::train::{Checkpoint, RunDir, evaluate};

/// Evaluation ids of `rewsac eval` start here, far above any training evaluation's.
const EXTERNAL_EVAL_ID: u64 = 1 << 40;

/// Arguments of `rewsac eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory.
    run_dir: PathBuf,
    /// Episodes to run.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    episodes: u64,
    /// A checkpoint (`checkpoints/latest.bin`) or policy snapshot (`checkpoints/policy-*.bin`);
    /// default: the latest checkpoint, or a pipeline run's newest policy snapshot.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
}

/// Loads the policy and prints the returns.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let dir = RunDir::at(&args.run_dir);
    let config = load_resolved(&dir.config_path())
        .with_context(|| format!("{} is not a run directory", args.run_dir.display()))?;
    let what = format!("rewsac eval {}", args.run_dir.display());
    crate::preflight::check_runs(&what, &[crate::preflight::evaluation(&config)?])?;
    let mut task = make_task(&config.run.task)?;
    let spec = task.spec().clone();
    let mut sac = Sac::<f32>::initial(spec.obs_dim, spec.act_dim, &config.sac, config.run.seed);
    let path = match &args.checkpoint {
        Some(path) => path.clone(),
        None => default_checkpoint(&dir)?,
    };
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    if bytes.starts_with(b"RWSP") {
        sac.state.policy = snapshot::decode(sac.nets.policy.layout(), &bytes)
            .with_context(|| format!("{} is not this run's policy", path.display()))?;
    } else {
        sac.state.policy = Checkpoint::load(&path)?.sac.policy;
        if sac.state.policy.len() != sac.nets.policy.num_params() {
            anyhow::bail!("{} does not hold this run's policy network", path.display());
        }
    }
    let episodes = args.episodes as usize;
    // A policy snapshot has no critics, so `rewsac eval` does not check them.
    let (result, _) =
        evaluate(task.as_mut(), &mut sac, episodes, config.run.seed, EXTERNAL_EVAL_ID, 0, None)?;
    for (e, (r, l)) in result.returns.iter().zip(&result.lengths).enumerate() {
        println!("episode {e}: return {r:.3}, length {l}");
    }
    println!(
        "{} {}: eval return {:.3} ± {:.3} over {} episodes ({})",
        config.run.algo.name(),
        config.run.task,
        result.return_mean,
        result.return_std,
        episodes,
        path.display()
    );
    Ok(())
}

/// A run's newest policy: `checkpoints/latest.bin` of a `rewsac train` run, else the newest
/// `checkpoints/policy-<step>.bin` (a `rewsac launch` run keeps its state in parts).
fn default_checkpoint(dir: &RunDir) -> anyhow::Result<std::path::PathBuf> {
    let latest = dir.latest_checkpoint();
    if latest.exists() {
        return Ok(latest);
    }
    dir.newest_policy_snapshot().ok_or_else(|| {
        anyhow::anyhow!(
            "{} holds no checkpoint and no policy snapshot yet: the run wrote none before it stopped",
            dir.checkpoints_dir().display()
        )
    })
}
