//! `rewsac-learner`: the learner of a pipeline run. Each iteration it takes the actors' real
//! rows, the weight network after weight-meta's meta step and the model-trainer's rollouts,
//! runs the `K` reweighted SAC updates and the real update, publishes the policy and the
//! critics, and writes the run's metrics (docs/design.md §2, the last row). Its loop is the
//! learner's half of [`rewsac_common::train::Trainer`], so a `sync` run is the single-process
//! run. Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::config::Algo;
use rewsac_common::env::make_task;
use rewsac_common::ipc::{Channel, FramePublisher, Stamp};
use rewsac_common::pipeline::codec::*;
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::{Freshness, RealIntake, SnapshotReader, recv_at};
use rewsac_common::pipeline::parts::{part_due, part_path, save_part};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::train::schedule::iterations;
use rewsac_common::train::{Checkpoint, Trainer};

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
    let config = ctx.config.clone();
    let spec = make_task(&config.run.task)?.spec().clone();
    let (obs, act) = (spec.obs_dim, spec.act_dim);
    let (mut trainer, first) = match args.resume_at {
        Some(t) => {
            let part = Checkpoint::load(&part_path(&ctx.dir, "learner", t))?;
            (Trainer::resume_pipeline_learner(&config, &args.run_dir, part)?, t + 1)
        }
        None => (Trainer::pipeline_learner(&config, &args.run_dir)?, 0),
    };
    // Its part of the run's checkpoint, when the other processes write theirs.
    let (part_config, part_dir) = (config.clone(), ctx.dir.clone());
    trainer.put_checkpoints_in(Box::new(move |iteration, checkpoint| {
        match part_due(&part_config, iteration) {
            true => save_part(&part_config, &part_dir, "learner", iteration, checkpoint),
            false => Ok(()),
        }
    }));
    let dims = (obs, act, set_samples(&config));
    let model_based = config.run.algo != Algo::Sac;
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, obs, act)?;
    let [weights, train, probe] =
        [Channel::Weights, Channel::ImaginedTrain, Channel::ImaginedProbe]
            .map(|c| e.subscriber::<f32>(c));
    let (train, probe) = (train?, probe?);
    let mut weights = SnapshotReader::new(weights?, Freshness::of(&config, false));
    let mut payload = Vec::new();
    encode_critic(&trainer.sac().state, &mut payload);
    let [policy, actor_policy, critic] = [Channel::Policy, Channel::ActorPolicy, Channel::Critic]
        .map(|c| e.publisher::<f32>(c, max_payload(&config, obs, act, c), 0));
    let (policy, actor_policy, critic) = (policy?, actor_policy?, critic?);
    ctx.start(|| {
        real.connect()?;
        [weights.subscriber(), &train, &probe].iter().try_for_each(|s| s.connect())?;
        [&policy, &actor_policy, &critic].iter().try_for_each(|p| p.connect())
    })?;
    // Resumed: the others start by reading the networks of the iteration before theirs.
    if first > 0 && trainer.learning() {
        publish(&trainer, first - 1, &mut payload, [&policy, &actor_policy], &critic)?;
    }
    let mut max_staleness = 0;
    let mut probes = vec![TransitionSets::default(); config.reweight.probe_temperatures.len()];
    for t in first..iterations(&config) {
        trainer.take_real(real.receive(t)?)?;
        if trainer.learning() {
            let mut meta = None;
            if trainer.meta_due()
                && let Some(frame) = weights.take(t)?
                && let Some(state) = trainer.reweight_state_mut()
            {
                meta = Some(decode_weights(frame.payload(), state)?);
            }
            max_staleness = max_staleness.max(weights.staleness(t));
            if model_based {
                let frame = recv_at(&train, t)?;
                if let Some(sets) = trainer.train_sets_mut() {
                    decode_sets_frame(&frame, dims, sets)?;
                }
                trainer.take_train_sets(meta)?;
            }
            if trainer.probes_due() {
                for (k, sets) in probes.iter_mut().enumerate() {
                    let frame = recv_at(&probe, t)?;
                    let h = frame.header();
                    if h.version != k as u64 {
                        anyhow::bail!(
                            "{}: probe {} arrived where probe {k} was due",
                            probe.service(),
                            h.version
                        );
                    }
                    decode_sets_frame(&frame, dims, sets)?;
                }
                trainer.take_probes(&probes)?;
            }
            trainer.imaginary_updates()?;
            trainer.real_updates()?;
        }
        // During the random steps the networks do not change, and nobody reads them.
        if trainer.learning() {
            publish(&trainer, t, &mut payload, [&policy, &actor_policy], &critic)?;
        }
        trainer.end_iteration()?;
        let (env_steps, last_return) = (trainer.env_steps(), trainer.last_return());
        let updates = trainer.sac().state.updates;
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = env_steps;
            b.updates = updates;
            b.last_return = last_return;
            b.max_staleness = max_staleness;
        })?;
        ctx.check_stop()?;
    }
    let mut summary = trainer.summary("");
    // The ensemble is the model-trainer's; the supervisor adds its checksum.
    summary.checksums.ensemble = None;
    std::fs::write(
        ctx.dir.checkpoints_dir().join("learner.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    ctx.finish()
}

/// Publishes the learner's policy (on both policy channels) and critics as those of iteration
/// `t`.
fn publish(
    trainer: &Trainer,
    t: u64,
    payload: &mut Vec<f32>,
    policy: [&FramePublisher<f32>; 2],
    critic: &FramePublisher<f32>,
) -> anyhow::Result<()> {
    let state = &trainer.sac().state;
    let stamp = Stamp { version: state.updates, iteration: t, rows: 1 };
    encode_policy(state, payload);
    policy.iter().try_for_each(|p| p.send(stamp, payload))?;
    encode_critic(state, payload);
    critic.send(stamp, payload)?;
    Ok(())
}
