//! `rewsac-model-trainer`: the model-trainer of a pipeline run (PE-SAC, ReW-PE-SAC). Each
//! iteration it adds the actors' real rows to its replay buffer, takes the learner's newest
//! policy, lets its [`ModelTrainer`] refit the ensemble and imagine, and publishes the meta
//! step's sets, the training rollouts and the probes (docs/design.md §2, the fit and imagine
//! rows). Started by `rewsac launch`, not by hand.

use clap::Parser;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::sac::Sac;
use rewsac_common::ipc::{Channel, IpcError};
use rewsac_common::pipeline::context::ProcessContext;
use rewsac_common::pipeline::intake::RealIntake;
use rewsac_common::pipeline::parts::{ModelTrainerPart, part_due, part_path, save_part};
use rewsac_common::pipeline::ports::{ImaginedOut, NetworksIn};
use rewsac_common::process::{ProcessArgs, exit_code};
use rewsac_common::replay::ReplayBuffer;
use rewsac_common::train::model_trainer::ModelTrainer;
use rewsac_common::train::schedule::{Due, iterations};
use rewsac_common::train::tensorboard::{EventFile, PIPELINE_PROCESSES};
use rewsac_common::train::{MetricsWriter, checksum_hex, load_framed};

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
    let mut model_trainer = ModelTrainer::new(&config)?;
    let dims = model_trainer.dims();
    let mut sac = Sac::initial(dims.0, dims.1, &config.sac, config.run.seed);
    let mut replay = ReplayBuffer::new(dims.0, dims.1, config.replay.capacity)?;
    let (mut first, mut model_bytes) = (0, 0);
    if let Some(t) = args.resume_at {
        let part: ModelTrainerPart = load_framed(&part_path(&ctx.dir, "model-trainer", t))?;
        model_trainer = ModelTrainer::restore(&config, part.model, part.fits)?;
        (replay, sac.state.policy) = (part.replay, part.policy);
        (first, model_bytes) = (t + 1, part.model_rows);
    }
    let mut model_rows = MetricsWriter::open(&ctx.dir.metrics_path("model"), model_bytes)?;
    // Its event file: the rows kept above, then every new one.
    let (process, streams) = PIPELINE_PROCESSES[1];
    model_rows.mirror_to(EventFile::shared_for_process(&ctx.dir, process, streams)?, "model");
    let e = &ctx.endpoint;
    let mut real = RealIntake::new(e, config.pipeline.actors, dims.0, dims.1)?;
    let mut networks = NetworksIn::new(e, &config, Channel::Policy, false)?;
    let mut out = ImaginedOut::new(e, &config, dims)?;
    ctx.start(|| {
        real.connect()?;
        networks.connect()?;
        out.connect()
    })?;
    let mut sets = TransitionSets::default();
    for t in first..iterations(&config) {
        let due = Due::of(&config, t);
        real.receive(t)?.push_into(&mut replay)?;
        networks.take(&due, &mut sac.state)?;
        if due.learning {
            let imagined = model_trainer.imagine(&due, &replay, &mut sac, &mut sets, &ctx.stop)?;
            // Stopped during the fit: its checkpoint is from before this iteration, which a
            // resume makes anew.
            let imagined = imagined.ok_or(IpcError::Stopped { service: "a model fit".into() })?;
            if let Some(row) = imagined.model_row(due.env_steps) {
                model_rows.write(&row)?;
            }
            out.send(&imagined, &sets, t)?;
        }
        if part_due(&config, t) {
            let (model, fits) = model_trainer.state();
            let (replay, policy) = (replay.clone(), sac.state.policy.clone());
            let part =
                ModelTrainerPart { replay, model, fits, policy, model_rows: model_rows.flush()? };
            save_part(&config, &ctx.dir, "model-trainer", t, &part)?;
        }
        ctx.progress(|b| {
            b.iterations = t + 1;
            b.env_steps = due.env_steps;
            b.updates = model_trainer.fits();
            b.max_staleness = b.max_staleness.max(networks.staleness(t));
        })?;
        ctx.check_stop()?;
    }
    model_rows.flush()?;
    let report = serde_json::json!({ "ensemble": checksum_hex(model_trainer.model_params()) });
    std::fs::write(ctx.dir.checkpoints_dir().join("model-trainer.json"), report.to_string())?;
    ctx.finish()
}
