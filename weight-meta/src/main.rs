//! `rewsac-weight-meta`: the weight-meta process of a ReW-PE-SAC pipeline run. Each iteration
//! it adds the actors' real rows to its replay buffer, takes the learner's newest critics and
//! policy, lets its [`WeightMeta`] take the meta step on the model-trainer's meta sets,
//! publishes the weight network, and merges the features of the training rollouts into its
//! statistics (docs/design.md §2, the meta-step row). Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::sac::Sac;
use rewsac_common::env::make_task;
use rewsac_common::ipc::Channel;
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::RealIntake;
use rewsac_common::pipeline::parts::{WeightMetaPart, part_due, part_path, save_part};
use rewsac_common::pipeline::ports::{NetworksIn, SetsIn, WeightsOut};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::replay::ReplayBuffer;
use rewsac_common::train::schedule::{Due, iterations};
use rewsac_common::train::weight_meta::WeightMeta;
use rewsac_common::train::{checksum_hex, load_framed};

/// The weight-meta process of a pipeline run (started by `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-weight-meta", version)]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    exit_code("weight-meta", &cli.args.run_id, run(&cli.args))
}

fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    let mut ctx = ProcessContext::join("weight-meta", args)?;
    let config = ctx.config.clone();
    let spec = make_task(&config.run.task)?.spec().clone();
    let dims = (spec.obs_dim, spec.act_dim);
    let mut sac = Sac::initial(dims.0, dims.1, &config.sac, config.run.seed);
    let mut replay = ReplayBuffer::new(dims.0, dims.1, config.replay.capacity)?;
    let mut weight_meta = WeightMeta::new(&config, dims.0, dims.1);
    let mut first = 0;
    if let Some(t) = args.resume_at {
        let part: WeightMetaPart = load_framed(&part_path(&ctx.dir, "weight-meta", t))?;
        weight_meta = WeightMeta::restore(&config, dims.0, dims.1, part.reweight)?;
        (replay, sac.state, first) = (part.replay, part.sac, t + 1);
    }
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, dims.0, dims.1)?;
    let mut networks = NetworksIn::new(e, &config, Channel::Policy, true)?;
    let meta = SetsIn::new(e, &config, dims, Channel::ImaginedMeta)?;
    let train = SetsIn::new(e, &config, dims, Channel::ImaginedTrain)?;
    let mut weights = WeightsOut::new(e, &config, dims)?;
    ctx.start(|| {
        real.connect()?;
        networks.connect()?;
        meta.connect()?;
        train.connect()?;
        weights.connect()
    })?;
    let mut sets = TransitionSets::default();
    for t in first..iterations(&config) {
        let due = Due::of(&config, t);
        real.receive(t)?.push_into(&mut replay)?;
        networks.take(&due, &mut sac.state)?;
        if due.learning {
            if due.meta {
                meta.receive(t, 0, &mut sets)?;
                if let Some(stats) = weight_meta.meta_step(&due, &replay, &sac, &sets)? {
                    weights.send(weight_meta.state(), &stats, t)?;
                }
            }
            train.receive(t, 0, &mut sets)?;
            weight_meta.observe(&sets);
        }
        if part_due(&config, t) {
            let (reweight, sac) = (weight_meta.state().clone(), sac.state.clone());
            let part = WeightMetaPart { replay: replay.clone(), reweight, sac };
            save_part(&config, &ctx.dir, "weight-meta", t, &part)?;
        }
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = due.env_steps;
            b.updates = weight_meta.state().meta_steps;
            b.max_staleness = b.max_staleness.max(networks.staleness(t));
        })?;
        ctx.check_stop()?;
    }
    let report = serde_json::json!({ "weights": checksum_hex(&weight_meta.state().theta_w) });
    std::fs::write(ctx.dir.checkpoints_dir().join("weight-meta.json"), report.to_string())?;
    ctx.finish()
}
