//! `rewsac-weight-meta`: the weight-meta process of a ReW-PE-SAC pipeline run. Each iteration
//! it adds the actors' real rows to its replay buffer, takes the meta step of the weight
//! network on the model-trainer's meta sets against the learner's newest critics and policy,
//! publishes the weight network, and merges the features of the training rollouts into its
//! statistics (docs/design.md §2, the meta-step row). Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::reweight::Reweighter;
use rewsac_common::algo::sac::Sac;
use rewsac_common::env::make_task;
use rewsac_common::ipc::{Channel, Stamp};
use rewsac_common::pipeline::codec::*;
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::{Freshness, RealIntake, SnapshotReader, recv_at};
use rewsac_common::pipeline::parts::{WeightMetaPart, part_due, part_path, save_part};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::replay::{Batch, ReplayBuffer};
use rewsac_common::rng::{INITIAL, Role, stream};
use rewsac_common::train::schedule::{iterations, learning, meta_due, policy_of};
use rewsac_common::train::weight_meta::meta_step;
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
    let (obs, act) = (spec.obs_dim, spec.act_dim);
    let seed = config.run.seed;
    let mut sac = Sac::initial(obs, act, &config.sac, seed);
    let mut replay = ReplayBuffer::new(obs, act, config.replay.capacity)?;
    let mut rng = stream(seed, Role::WeightMeta, INITIAL);
    let mut reweighter = Reweighter::new(obs, act, &config.reweight, &mut rng);
    let mut first = 0;
    if let Some(t) = args.resume_at {
        let part: WeightMetaPart = load_framed(&part_path(&ctx.dir, "weight-meta", t))?;
        replay = part.replay;
        reweighter = Reweighter::restore(obs, act, &config.reweight, part.reweight)
            .map_err(anyhow::Error::msg)?;
        sac.state = part.sac;
        first = t + 1;
    }
    let dims = (obs, act, set_samples(&config));
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, obs, act)?;
    let [policy, critic, meta, train] =
        [Channel::Policy, Channel::Critic, Channel::ImaginedMeta, Channel::ImaginedTrain]
            .map(|c| e.subscriber::<f32>(c));
    let (meta, train) = (meta?, train?);
    let freshness = Freshness::of(&config, false);
    let mut policy = SnapshotReader::new(policy?, freshness);
    let mut critic = SnapshotReader::new(critic?, freshness);
    let mut payload = Vec::new();
    encode_weights(&reweighter.state, &Default::default(), &mut payload);
    let weights =
        e.publisher::<f32>(Channel::Weights, max_payload(&config, obs, act, Channel::Weights), 0)?;
    ctx.start(|| {
        real.connect()?;
        [policy.subscriber(), critic.subscriber(), &meta, &train]
            .iter()
            .try_for_each(|s| s.connect())?;
        weights.connect()
    })?;
    let (mut sets, mut batch) = (TransitionSets::default(), Batch::default());
    let per_iteration = config.pipeline.steps_per_iteration();
    for t in first..iterations(&config) {
        real.receive(t)?.push_into(&mut replay)?;
        let env_steps = (t + 1) * per_iteration;
        if let Some(previous) = policy_of(&config, t) {
            if let Some(frame) = policy.take(previous)? {
                decode_policy(frame.payload(), &mut sac.state)?;
            }
            if let Some(frame) = critic.take(previous)? {
                decode_critic(frame.payload(), &mut sac.state)?;
            }
        }
        if learning(&config, env_steps) {
            if meta_due(&config, env_steps) {
                decode_sets_frame(&recv_at(&meta, t)?, dims, &mut sets)?;
                let stats = meta_step(
                    &mut reweighter,
                    &config,
                    env_steps,
                    &replay,
                    &sac,
                    &sets,
                    &mut batch,
                )?;
                encode_weights(&reweighter.state, &stats, &mut payload);
                weights.send(
                    Stamp { version: reweighter.state.version, iteration: t, rows: 1 },
                    &payload,
                )?;
            }
            // The training rollouts' features join the statistics, as in the learner's replica.
            decode_sets_frame(&recv_at(&train, t)?, dims, &mut sets)?;
            reweighter.observe(&sets);
        }
        if part_due(&config, t) {
            let (reweight, sac) = (reweighter.state.clone(), sac.state.clone());
            let part = WeightMetaPart { replay: replay.clone(), reweight, sac };
            save_part(&config, &ctx.dir, "weight-meta", t, &part)?;
        }
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = env_steps;
            b.updates = reweighter.state.meta_steps;
            let due = t.saturating_sub(1);
            b.max_staleness = b.max_staleness.max(policy.staleness(due)).max(critic.staleness(due));
        })?;
        ctx.check_stop()?;
    }
    let report = serde_json::json!({ "weights": checksum_hex(&reweighter.state.theta_w) });
    std::fs::write(ctx.dir.checkpoints_dir().join("weight-meta.json"), report.to_string())?;
    ctx.finish()
}
