//! `rewsac-learner`: the learner of a pipeline run. Each iteration it gives its
//! [`Learner`] the actors' real rows, the weight network after weight-meta's meta step and
//! the model-trainer's rollouts, lets it update, publishes the policy and the critics, and
//! writes its part of the checkpoint when due (docs/design.md §2, the last row). The single
//! process runs the same role ([`rewsac_common::train::Trainer`]), so a `sync` run is the
//! single-process run. Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::env::make_task;
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::RealIntake;
use rewsac_common::pipeline::parts::{part_due, part_path, save_part};
use rewsac_common::pipeline::ports::{ImaginedIn, NetworksOut};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::train::learner::{Deployment, Learner};
use rewsac_common::train::load_framed;
use rewsac_common::train::schedule::{Due, iterations};

/// The learner of a pipeline run (started by `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-learner", version)]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    exit_code("learner", &cli.args.run_id, run(&cli.args))
}

fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    let mut ctx = ProcessContext::join("learner", args)?;
    let (config, root) = (ctx.config.clone(), &args.run_dir);
    let spec = make_task(&config.run.task)?.spec().clone();
    let dims = (spec.obs_dim, spec.act_dim);
    let (mut learner, first) = match args.resume_at {
        Some(t) => {
            let part = load_framed(&part_path(&ctx.dir, "learner", t))?;
            (Learner::restore(&config, root, part, Deployment::Pipeline)?, t + 1)
        }
        None => (Learner::new(&config, root, Deployment::Pipeline)?, 0),
    };
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, dims.0, dims.1)?;
    let mut imagined = ImaginedIn::new(e, &config, dims)?;
    let mut networks = NetworksOut::new(e, &config, dims)?;
    ctx.start(|| {
        real.connect()?;
        imagined.connect()?;
        networks.connect()
    })?;
    // Resumed: the others start by reading the networks of the iteration before theirs.
    if first > 0 && Due::of(&config, first - 1).learning {
        networks.publish(&learner.sac().state, first - 1)?;
    }
    let mut max_staleness = 0;
    for t in first..iterations(&config) {
        let due = Due::of(&config, t);
        learner.take_real(real.receive(t)?)?;
        // During the random steps the networks do not change, and nobody reads them.
        if due.learning {
            max_staleness = max_staleness.max(imagined.feed(&due, &mut learner)?);
            learner.update()?;
            networks.publish(&learner.sac().state, t)?;
        }
        if learner.end_iteration()? {
            let state = learner.checkpoint()?;
            if part_due(&config, t) {
                save_part(&config, &ctx.dir, "learner", t, &state)?;
            }
        }
        let (env_steps, last_return) = (learner.env_steps(), learner.last_return());
        let updates = learner.sac().state.updates;
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = env_steps;
            b.updates = updates;
            b.last_return = last_return;
            b.max_staleness = max_staleness;
        })?;
        ctx.check_stop()?;
    }
    let summary = serde_json::to_string_pretty(&learner.summary(""))?;
    std::fs::write(ctx.dir.checkpoints_dir().join("learner.json"), summary)?;
    ctx.finish()
}
