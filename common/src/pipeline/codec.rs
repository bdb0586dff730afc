//! The payloads of the pipeline's channels: how each message of Algorithm 1 is laid out in a
//! frame's `[f32]` payload, and read back with every length checked against this run's
//! networks and sets.
//!
//! | channel | payload |
//! |---|---|
//! | `real` | [`RealBatch`] rows |
//! | `policy` | `θ_π` |
//! | `critic` | `θ_q`, `θ̄_q`, `log α` |
//! | `imagined/*` | one row per transition set (see [`sets_width`]) |
//! | `weights` | `θ_w`, the feature statistics, meta steps, version |

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::{MetaStats, ReweightState, WeightNet};
use crate::algo::sac::{SacNets, SacState};
use crate::config::Config;
use crate::ipc::{Channel, DecodeError, Frame, WordReader, WordWriter};
use crate::pipeline::context::MESSAGE_MAX;
use crate::train::real_batch::RealBatch;

/// The longest payload `channel` carries in `config`'s run on a task of `obs_dim`-wide states
/// and `act_dim` actions, in elements (`f32`, or bytes on `heartbeat` and `control`): what its
/// publishers are made for, and so what its shared memory holds.
pub fn max_payload(config: &Config, obs_dim: usize, act_dim: usize, channel: Channel) -> usize {
    let nets = || SacNets::for_config(obs_dim, act_dim, &config.sac);
    let sets = |count: usize| count * sets_width(obs_dim, act_dim, set_samples(config));
    let (h, r) = (config.imagine.horizon, &config.reweight);
    match channel {
        Channel::Real => {
            config.pipeline.steps_per_actor as usize * RealBatch::width_of(obs_dim, act_dim)
        }
        Channel::Policy | Channel::ActorPolicy => nets().policy.num_params(),
        // θ_q and θ̄_q, each the twin critics, and log α.
        Channel::Critic => 2 * nets().twin_len() + 1,
        // One frame holds one imagination of `horizon` sets a rollout.
        Channel::ImaginedMeta => sets(r.meta_rollouts * h),
        Channel::ImaginedTrain => {
            let per_iteration = config.pipeline.steps_per_iteration() as usize;
            sets(config.imagine.rollouts * per_iteration * h)
        }
        Channel::ImaginedProbe => sets(r.probe_rollouts * h),
        Channel::Weights => {
            let dim = TransitionSets::feature_dim(obs_dim, act_dim);
            let theta_w = WeightNet::new(dim, r.gru_hidden).num_params();
            weights_len(theta_w, dim)
        }
        Channel::Heartbeat | Channel::Control => MESSAGE_MAX,
    }
}

/// Words of a weights snapshot of `theta_w` parameters and `dim` features: `θ_w`, the
/// statistics' count (u64) and three f64 columns, meta steps and version (u64 each), then
/// the meta step's statistics (f64 each).
fn weights_len(theta_w: usize, dim: usize) -> usize {
    theta_w + 2 + 6 * dim + 4 + 2 * MetaStats::LEN
}

/// `θ_π` into `out` (replacing its contents).
pub fn encode_policy(sac: &SacState<f32>, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(&sac.policy);
}

/// Replaces `sac`'s `θ_π` with the payload's.
///
/// # Errors
/// If the payload is not a policy of this network's size.
pub fn decode_policy(payload: &[f32], sac: &mut SacState<f32>) -> Result<(), DecodeError> {
    let mut r = WordReader::new(payload, "policy snapshot");
    let policy = r.f32s(sac.policy.len())?;
    r.finish()?;
    sac.policy.copy_from_slice(policy);
    Ok(())
}

/// `θ_q`, `θ̄_q` and `log α` into `out` (replacing its contents).
pub fn encode_critic(sac: &SacState<f32>, out: &mut Vec<f32>) {
    sac.critic_vector(out);
}

/// Replaces `sac`'s critics, targets and `log α` with the payload's.
///
/// # Errors
/// If the payload is not a critic snapshot of this network's size.
pub fn decode_critic(payload: &[f32], sac: &mut SacState<f32>) -> Result<(), DecodeError> {
    let mut r = WordReader::new(payload, "critic snapshot");
    let (q, target) = (r.f32s(sac.q.len())?, r.f32s(sac.q_target.len())?);
    let log_alpha = r.f32s(1)?[0];
    r.finish()?;
    sac.q.copy_from_slice(q);
    sac.q_target.copy_from_slice(target);
    sac.log_alpha = log_alpha;
    Ok(())
}

/// Samples a set holds in `config`'s run: `M·B`.
pub fn set_samples(config: &Config) -> usize {
    config.model.members * config.imagine.samples_per_member
}

/// Reads a received `imagined/*` frame into `out`, as [`decode_sets`] with the frame's rows
/// and width.
///
/// # Errors
/// As [`decode_sets`].
pub fn decode_sets_frame(
    frame: &Frame<f32>,
    dims: (usize, usize, usize),
    out: &mut TransitionSets,
) -> Result<(), DecodeError> {
    let h = frame.header();
    decode_sets(frame.payload(), (h.rows as usize, h.width as usize), dims, out)
}

/// Floats per set row: `ŝ`, `a`, the `S` rewards, the `S` next states, the `S` terminal
/// flags, the rollout id and depth (u32 words), and the feature row.
pub fn sets_width(obs_dim: usize, act_dim: usize, samples: usize) -> usize {
    let features = TransitionSets::feature_dim(obs_dim, act_dim);
    obs_dim + act_dim + samples * (obs_dim + 2) + 2 + features
}

/// The sets into `out` (replacing its contents), one row each; returns the number of rows.
pub fn encode_sets(sets: &TransitionSets, out: &mut Vec<f32>) -> usize {
    let (o, a, s) = (sets.obs_dim, sets.act_dim, sets.samples);
    let f = TransitionSets::feature_dim(o, a);
    out.clear();
    out.reserve(sets.len() * sets_width(o, a, s));
    let mut w = WordWriter::new(out);
    for i in 0..sets.len() {
        w.f32s(&sets.states[i * o..(i + 1) * o]);
        w.f32s(&sets.actions[i * a..(i + 1) * a]);
        w.f32s(&sets.rewards[i * s..(i + 1) * s]);
        w.f32s(&sets.next_states[i * s * o..(i + 1) * s * o]);
        w.f32s(&sets.terminals[i * s..(i + 1) * s]);
        w.u32(sets.rollout[i]);
        w.u32(sets.depth[i]);
        w.f32s(&sets.features[i * f..(i + 1) * f]);
    }
    sets.len()
}

/// Reads `rows` set rows of `width` floats into `out` (whose buffers are reused), for a task
/// of `obs_dim`-wide states and `act_dim` actions with `samples` samples a set.
///
/// # Errors
/// If the width is not this run's or the payload does not hold `rows` rows.
pub fn decode_sets(
    payload: &[f32],
    (rows, width): (usize, usize),
    (obs_dim, act_dim, samples): (usize, usize, usize),
    out: &mut TransitionSets,
) -> Result<(), DecodeError> {
    let mut r = WordReader::new(payload, "transition sets");
    let expected = sets_width(obs_dim, act_dim, samples);
    if width != expected {
        let reason = format!("rows of {width} floats, this run's sets are {expected} wide");
        return Err(r.mismatch(reason));
    }
    let f = TransitionSets::feature_dim(obs_dim, act_dim);
    out.obs_dim = obs_dim;
    out.act_dim = act_dim;
    out.samples = samples;
    for v in [&mut out.states, &mut out.actions, &mut out.rewards, &mut out.next_states] {
        v.clear();
    }
    out.terminals.clear();
    out.features.clear();
    out.rollout.clear();
    out.depth.clear();
    for _ in 0..rows {
        out.states.extend_from_slice(r.f32s(obs_dim)?);
        out.actions.extend_from_slice(r.f32s(act_dim)?);
        out.rewards.extend_from_slice(r.f32s(samples)?);
        out.next_states.extend_from_slice(r.f32s(samples * obs_dim)?);
        out.terminals.extend_from_slice(r.f32s(samples)?);
        out.rollout.push(r.u32()?);
        out.depth.push(r.u32()?);
        out.features.extend_from_slice(r.f32s(f)?);
    }
    r.finish()
}

/// What the learner needs of the weight network after a meta step: `θ_w`, the feature
/// statistics, the meta steps and the version (not the optimiser, which only weight-meta
/// steps), and what the step measured (for the weights row), into `out` (replacing its
/// contents).
pub fn encode_weights(state: &ReweightState, meta: &MetaStats, out: &mut Vec<f32>) {
    out.clear();
    let mut w = WordWriter::new(out);
    w.f32s(&state.theta_w);
    let (count, mean, m2, scale) = state.features.sums();
    w.u64(count);
    for column in [mean, m2, scale] {
        w.f64s(column);
    }
    w.u64(state.meta_steps);
    w.u64(state.version);
    w.f64s(&meta.to_array());
}

/// Replaces `state`'s `θ_w`, statistics, meta steps and version with the payload's and
/// returns the meta step's statistics; leaves `state` as it was if the payload does not fit.
///
/// # Errors
/// If the payload is not a weight network of this size.
pub fn decode_weights(
    payload: &[f32],
    state: &mut ReweightState,
) -> Result<MetaStats, DecodeError> {
    let mut r = WordReader::new(payload, "weights snapshot");
    let expected = weights_len(state.theta_w.len(), state.features.dim());
    if payload.len() != expected {
        let reason =
            format!("{} words, this weight network's snapshot has {expected}", payload.len());
        return Err(r.mismatch(reason));
    }
    let theta_w = r.f32s(state.theta_w.len())?;
    state.theta_w.copy_from_slice(theta_w);
    let dim = state.features.dim();
    let (count, mean, m2, scale) = state.features.sums_mut();
    *count = r.u64()?;
    for column in [mean, m2, scale] {
        r.f64s_into(dim, column)?;
    }
    state.meta_steps = r.u64()?;
    state.version = r.u64()?;
    let mut stats = [0.0; MetaStats::LEN];
    for value in &mut stats {
        *value = f64::from_bits(r.u64()?);
    }
    r.finish()?;
    Ok(MetaStats::from_array(&stats))
}
