//! `rewsac-model-trainer`: the model-trainer of a pipeline run (PE-SAC, ReW-PE-SAC). Each
//! iteration it adds the actors' real rows to its replay buffer, refits the ensemble when due,
//! and imagines the meta step's sets, the training rollouts and the probes (docs/design.md §2, the
//! fit and imagine rows). Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::sac::Sac;
use rewsac_common::env::make_task;
use rewsac_common::ipc::{Channel, FramePublisher, IpcError, Stamp};
use rewsac_common::pipeline::codec::{decode_policy, encode_sets, max_payload};
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::{Freshness, RealIntake, SnapshotReader};
use rewsac_common::pipeline::parts::{ModelTrainerPart, part_due, part_path, save_part};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::replay::ReplayBuffer;
use rewsac_common::train::imagination::Imagination;
use rewsac_common::train::load_framed;
use rewsac_common::train::schedule::{fit_due, iterations, learning, meta_due, policy_of};
use rewsac_common::train::tensorboard::{EventFile, PIPELINE_PROCESSES};
use rewsac_common::train::{MetricsWriter, checksum_hex};

/// The model-trainer of a pipeline run (started by `rewsac launch`).
#[derive(Parser)]
#[command(name = "rewsac-model-trainer", version)]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    exit_code("model-trainer", &cli.args.run_id, run(&cli.args))
}

fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    let mut ctx = ProcessContext::join("model-trainer", args)?;
    let config = ctx.config.clone();
    let task = make_task(&config.run.task)?;
    let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
    let mut sac = Sac::initial(obs, act, &config.sac, config.run.seed);
    let mut replay = ReplayBuffer::new(obs, act, config.replay.capacity)?;
    let mut imagination = Imagination::new(&config, obs, act);
    let (mut first, mut model_bytes) = (0, 0);
    if let Some(t) = args.resume_at {
        let part: ModelTrainerPart = load_framed(&part_path(&ctx.dir, "model-trainer", t))?;
        replay = part.replay;
        imagination.restore(part.model, part.fits).map_err(anyhow::Error::msg)?;
        sac.state.policy = part.policy;
        (first, model_bytes) = (t + 1, part.model_rows);
    }
    let mut model_rows = MetricsWriter::open(&ctx.dir.metrics_path("model"), model_bytes)?;
    // Its event file: the rows kept above, then every new one.
    let (process, streams) = PIPELINE_PROCESSES[1];
    model_rows.mirror_to(EventFile::shared_for_process(&ctx.dir, process, streams)?, "model");
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, obs, act)?;
    let mut policy =
        SnapshotReader::new(e.subscriber(Channel::Policy)?, Freshness::of(&config, false));
    let [meta, train, probe] =
        [Channel::ImaginedMeta, Channel::ImaginedTrain, Channel::ImaginedProbe]
            .map(|c| e.publisher::<f32>(c, max_payload(&config, obs, act, c), 0));
    let (meta, train, probe) = (meta?, train?, probe?);
    ctx.start(|| {
        real.connect()?;
        policy.subscriber().connect()?;
        [&meta, &train, &probe].iter().try_for_each(|p| p.connect())
    })?;
    let (mut sets, mut payload) = (TransitionSets::default(), Vec::new());
    let send = |publisher: &FramePublisher<f32>,
                sets: &TransitionSets,
                version,
                t,
                payload: &mut Vec<f32>| {
        let rows = encode_sets(sets, payload) as u64;
        publisher.send(Stamp { version, iteration: t, rows }, payload)
    };
    let per_iteration = config.pipeline.steps_per_iteration();
    for t in first..iterations(&config) {
        real.receive(t)?.push_into(&mut replay)?;
        let env_steps = (t + 1) * per_iteration;
        if let Some(previous) = policy_of(&config, t)
            && let Some(frame) = policy.take(previous)?
        {
            decode_policy(frame.payload(), &mut sac.state)?;
        }
        if learning(&config, env_steps) {
            if fit_due(&config, env_steps) {
                let Some(report) = imagination.refit_unless_stopped(&config, &replay, &ctx.stop)
                else {
                    // Its checkpoint is from before this iteration, which a resume makes anew.
                    return Err(IpcError::Stopped { service: "a model fit".into() }.into());
                };
                model_rows.write(&imagination.row(env_steps, &report))?;
            }
            if meta_due(&config, env_steps) {
                let task = task.as_ref();
                if let Some(s) = imagination.imagine_meta(&config, env_steps, task, &replay)? {
                    send(&meta, s, 0, t, &mut payload)?;
                }
            }
            imagination.imagine_train(
                &config,
                env_steps,
                task.as_ref(),
                &replay,
                &mut sac,
                &mut sets,
            )?;
            send(&train, &sets, 0, t, &mut payload)?;
            let task = task.as_ref();
            if let Some(probes) =
                imagination.imagine_probes(&config, env_steps, task, &replay, &mut sac)?
            {
                for (k, s) in probes.iter().enumerate() {
                    send(&probe, s, k as u64, t, &mut payload)?;
                }
            }
        }
        if part_due(&config, t) {
            let (model, fits) = imagination.state();
            let model_rows = model_rows.flush()?;
            let policy = sac.state.policy.clone();
            let part = ModelTrainerPart { replay: replay.clone(), model, fits, policy, model_rows };
            save_part(&config, &ctx.dir, "model-trainer", t, &part)?;
        }
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = env_steps;
            b.updates = imagination.fits();
            b.max_staleness = b.max_staleness.max(policy.staleness(t.saturating_sub(1)));
        })?;
        ctx.check_stop()?;
    }
    model_rows.flush()?;
    let report = serde_json::json!({ "ensemble": checksum_hex(imagination.model_params()) });
    std::fs::write(ctx.dir.checkpoints_dir().join("model-trainer.json"), report.to_string())?;
    ctx.finish()
}
