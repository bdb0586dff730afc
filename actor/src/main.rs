//! `rewsac-actor`: one actor of a pipeline run. Each iteration it takes
//! `pipeline.steps_per_actor` env steps of its own task instance with the newest policy
//! snapshot and publishes them on `real` (docs/design.md §2, the interact row). Started by
//! `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::sac::Sac;
use rewsac_common::ipc::{Channel, Stamp};
use rewsac_common::pipeline::codec::max_payload;
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::parts::{ActorPart, part_due, part_path, save_part};
use rewsac_common::pipeline::ports::NetworksIn;
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::train::actor::Actor;
use rewsac_common::train::load_framed;
use rewsac_common::train::real_batch::RealBatch;
use rewsac_common::train::schedule::{Due, iterations};

/// One actor of a pipeline run (started by `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-actor", version)]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
    /// This actor's id, 0 to `pipeline.actors − 1`.
    #[arg(long)]
    actor_id: usize,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let name = format!("actor-{}", cli.actor_id);
    exit_code(&name, &cli.args.run_id, run(&name, &cli))
}

fn run(name: &str, cli: &Cli) -> anyhow::Result<()> {
    let mut ctx = ProcessContext::join(name, &cli.args)?;
    let config = ctx.config.clone();
    let id = cli.actor_id;
    if id >= config.pipeline.actors {
        anyhow::bail!(
            "--actor-id {id}, but the run has pipeline.actors = {}",
            config.pipeline.actors
        );
    }
    let spec = rewsac_common::env::make_task(&config.run.task)?.spec().clone();
    let (obs, act) = (spec.obs_dim, spec.act_dim);
    // The learner's initial policy, drawn from the same stream.
    let mut sac = Sac::initial(obs, act, &config.sac, config.run.seed);
    let (mut actor, first) = match cli.args.resume_at {
        Some(t) => {
            let part: ActorPart = load_framed(&part_path(&ctx.dir, name, t))?;
            sac.state.policy = part.policy;
            (Actor::restore(&config, id, &part.actor)?, t + 1)
        }
        None => (Actor::new(&config, id)?, 0),
    };
    let mut rows = RealBatch::new(obs, act);
    let longest = max_payload(&config, obs, act, Channel::Real);
    let real = ctx.endpoint.publisher::<f32>(Channel::Real, longest, id as u32)?;
    let mut networks = NetworksIn::new(&ctx.endpoint, &config, Channel::ActorPolicy, false)?;
    ctx.start(|| {
        real.connect()?;
        networks.connect()
    })?;
    for t in first..iterations(&config) {
        ctx.check_stop()?;
        let due = Due::of(&config, t);
        networks.take(&due, &mut sac.state)?;
        rows.clear();
        actor.interact(&mut sac, &config, t, &mut rows)?;
        real.send(Stamp { version: 0, iteration: t, rows: rows.len() as u64 }, rows.as_slice())?;
        if part_due(&config, t) {
            let part = ActorPart { actor: actor.state(), policy: sac.state.policy.clone() };
            save_part(&config, &ctx.dir, name, t, &part)?;
        }
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = due.env_steps;
            b.max_staleness = b.max_staleness.max(networks.staleness(t));
        })?;
    }
    ctx.finish()
}
