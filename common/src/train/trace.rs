//! A SAC run that writes down every draw it takes and everything it computes, so that a
//! reference implementation can replay the same run in lockstep and show where the two part
//! (`deploy/peers/sb3_sac_lockstep.py` replays it in Stable-Baselines3).
//!
//! The loop is the trainer's for `--algo sac`: the same streams, the same phases (the
//! crate-private `train::sac_step`), the same order of act, store, reset, update. It leaves out
//! evaluation and checkpoints, which do not touch training. In f32 a trace's learner ends exactly where
//! `rewsac train` ends (test `trace::the_f32_trace_is_the_trainers_run`); in f64 two
//! implementations of one algorithm differ by rounding only, so they stay together for
//! thousands of updates and a difference of method shows as a jump.
//!
//! Files in the output directory, little-endian f64 unless said:
//! - `meta.json`: task, dimensions (`obs_dim`, `act_dim`, `nq`, `nv`), `steps`,
//!   `random_steps`, `batch_size`, `hidden`, `record_every`, `precision` and SAC's
//!   hyper-parameters (`gamma`, `tau`, `lr`, `init_alpha`, `target_entropy_scale`,
//!   `squash_epsilon`);
//! - `init.f64`: `θ_Q` (both critics), `θ_π` and `log α` at the start;
//! - `resets.f64`: `qpos` and `qvel` after the reset of episode `e`, for every `e` up to
//!   `steps` (a reset's draw does not depend on the run, so a replay that parts from this run
//!   still finds its resets here);
//! - `explore.f64`: per env step, the random action (during the random steps) or π's noise `ε`;
//! - `steps.f64`: per env step the stored transition: `s`, `a`, `r`, `s'`, terminated,
//!   truncated (`s`, `a`, `r`, `s'` are the f32 values the replay buffer holds);
//! - `updates.f64`: per update, the minibatch's indices, then `ε'` and `ε` (`A × n` each);
//! - `stats.f64`: per update, `J_Q`, `J_π`, `α`, entropy, mean `Q₁`;
//! - `params.f64`: after every `record_every`-th update and after the last: `θ_Q`, `θ̄_Q`,
//!   `θ_π`, `log α`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::Context;

use super::sac_step::{Minibatch, explore, real_update, widen};
use crate::algo::sac::{Sac, SacState};
use crate::config::Config;
use crate::env::make_task;
use crate::nn::Scalar;
use crate::replay::{Batch, ReplayBuffer, Transition};
use crate::rng::{Role, stream};

/// One output file of f64 values.
struct Values(BufWriter<File>);

impl Values {
    fn create(dir: &Path, name: &str) -> anyhow::Result<Self> {
        let path = dir.join(name);
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Self(BufWriter::new(file)))
    }

    fn put<T: Scalar>(&mut self, values: &[T]) -> std::io::Result<()> {
        values.iter().try_for_each(|v| self.0.write_all(&v.f64().to_le_bytes()))
    }
}

fn put_params<T: Scalar>(out: &mut Values, s: &SacState<T>, target: bool) -> std::io::Result<()> {
    out.put(&s.q)?;
    if target {
        out.put(&s.q_target)?;
    }
    out.put(&s.policy)?;
    out.put(&[s.log_alpha])
}

fn narrow<T: Scalar>(from: &[T], to: &mut [f32]) {
    to.iter_mut().zip(from).for_each(|(t, f)| *t = f.f64() as f32);
}

/// Runs `config` (SAC) with its learner in precision `T`, writing the trace files into `dir`
/// (created if missing); returns the learner's final state.
///
/// # Errors
/// An unknown task, a replay capacity the machine cannot hold, or a file that cannot be
/// written.
pub fn trace_sac<T: Scalar>(
    config: &Config,
    record_every: u64,
    dir: &Path,
) -> anyhow::Result<SacState<T>> {
    anyhow::ensure!(record_every > 0, "record_every must be at least 1");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (seed, steps, random_steps) = (config.run.seed, config.run.steps, config.sac.random_steps);
    let mut task = make_task(&config.run.task)?;
    task.reset(&mut stream(seed, Role::Reset, 0));
    let spec = task.spec().clone();
    let (od, ad) = (spec.obs_dim, spec.act_dim);
    let mut sac = Sac::<T>::initial(od, ad, &config.sac, seed);
    let mut replay = ReplayBuffer::new(od, ad, config.replay.capacity)?;
    let meta = serde_json::json!({
        "task": config.run.task, "obs_dim": od, "act_dim": ad,
        "nq": task.qpos().len(), "nv": task.qvel().len(), "steps": steps,
        "random_steps": random_steps, "batch_size": config.sac.batch_size,
        "updates_per_step": config.sac.updates_per_step, "hidden": config.sac.hidden,
        "record_every": record_every, "precision": T::BYTES * 8, "gamma": config.sac.gamma,
        "tau": config.sac.tau, "lr": config.sac.lr, "init_alpha": config.sac.init_alpha,
        "target_entropy_scale": config.sac.target_entropy_scale,
        "squash_epsilon": config.sac.squash_epsilon,
    });
    std::fs::write(dir.join("meta.json"), serde_json::to_string_pretty(&meta)?)?;
    let open = |name: &str| Values::create(dir, &format!("{name}.f64"));
    let (mut init, mut resets, mut explored) = (open("init")?, open("resets")?, open("explore")?);
    let (mut stored, mut updates) = (open("steps")?, open("updates")?);
    let (mut stats, mut params) = (open("stats")?, open("params")?);
    put_params(&mut init, &sac.state, false)?;
    let mut resetter = make_task(&config.run.task)?;
    for episode in 0..=steps {
        resetter.reset(&mut stream(seed, Role::Reset, episode));
        resets.put(resetter.qpos())?;
        resets.put(resetter.qvel())?;
    }

    let (mut obs, mut next_obs, mut unit32) = (vec![0f32; od], vec![0f32; od], vec![0f32; ad]);
    let (mut obs_t, mut unit) = (Vec::with_capacity(od), vec![T::zero(); ad]);
    let mut action = vec![0f64; ad];
    let (mut batch, mut minibatch) = (Batch::default(), Minibatch::<T>::default());
    let mut episodes = 0u64;
    for env_step in 0..steps {
        task.observation_f32(&mut obs);
        widen(&obs, &mut obs_t);
        explore(&mut sac, &obs_t, seed, env_step, random_steps, &mut unit);
        explored.put(if env_step < random_steps { &unit } else { sac.last_noise().1 })?;
        narrow(&unit, &mut unit32);
        spec.action_from_unit(&unit32, &mut action);
        let step = task.step(&action)?;
        task.observation_f32(&mut next_obs);
        let reward = step.reward as f32;
        replay.push(Transition {
            obs: &obs,
            action: &unit32,
            reward,
            next_obs: &next_obs,
            terminated: step.terminated,
            truncated: step.truncated,
        })?;
        for part in [&obs[..], &unit32, &[reward], &next_obs] {
            stored.put(part)?;
        }
        stored.put(&[f64::from(u8::from(step.terminated)), f64::from(u8::from(step.truncated))])?;
        if step.terminated || step.truncated {
            episodes += 1;
            task.reset(&mut stream(seed, Role::Reset, episodes));
        }
        if env_step + 1 < random_steps {
            continue;
        }
        for _ in 0..config.sac.updates_per_step {
            let n = config.sac.batch_size;
            let s = real_update(&mut sac, &replay, seed, n, &mut batch, &mut minibatch)?;
            let indices: Vec<f64> = batch.indices.iter().map(|&i| i as f64).collect();
            updates.put(&indices)?;
            let (eps_next, eps) = sac.last_noise();
            updates.put(eps_next)?;
            updates.put(eps)?;
            stats.put(&[s.critic_loss, s.actor_loss, s.alpha, s.entropy, s.q_mean])?;
            let last = env_step + 1 == steps;
            if sac.state.updates.is_multiple_of(record_every) || last {
                put_params(&mut params, &sac.state, true)?;
            }
        }
    }
    for mut file in [init, resets, explored, stored, updates, stats, params] {
        file.0.flush()?;
    }
    Ok(sac.state)
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;

    use super::*;
    use crate::config::{Overrides, Preset, resolve};
    use crate::train::{Checkpoint, RunDir, TrainOptions, train};

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("rewsac-trace-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn the_f32_trace_is_the_trainers_run() {
        let sets = ["run.algo=\"sac\"", "run.task=\"Hopper-v5\"", "run.steps=400"]
            .into_iter()
            .chain(["sac.random_steps=150", "sac.hidden=[32, 32]", "sac.batch_size=32"])
            .map(String::from)
            .collect();
        let config = resolve(Preset::Smoke, &Overrides { sets, ..Overrides::default() })
            .unwrap_or_else(|e| panic!("{e}"));
        let (run_dir, trace_dir) = (scratch("run"), scratch("files"));
        let stop = AtomicBool::new(false);
        let options = TrainOptions {
            run_dir: &run_dir,
            resume: false,
            stop: &stop,
            progress: &mut |_| {},
            build: "test",
        };
        train(&config, options).unwrap_or_else(|e| panic!("{e:#}"));
        let trained = Checkpoint::load(&RunDir::at(&run_dir).latest_checkpoint())
            .unwrap_or_else(|e| panic!("{e}"));
        let traced = trace_sac::<f32>(&config, 100, &trace_dir).unwrap_or_else(|e| panic!("{e:#}"));
        assert!(traced.updates > 200, "the run must update: {} updates", traced.updates);
        assert_eq!(traced, trained.sac, "the trace's learner must end where the trainer's does");
        let steps = std::fs::metadata(trace_dir.join("steps.f64")).map(|m| m.len()).unwrap_or(0);
        assert_eq!(steps, 400 * (11 + 3 + 1 + 11 + 2) * 8, "one stored transition per env step");
        let _ = std::fs::remove_dir_all(&run_dir);
        let _ = std::fs::remove_dir_all(&trace_dir);
    }
}
