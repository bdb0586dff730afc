//! Imaginary transition sets (docs/design.md §3, the paper's §Dynamics Model): trajectory sampling
//! through the ensemble.
//!
//! From an imagined state `ŝ_t` and action `a_t`, each of the `B` members gives
//! `N(ŝ_t + μ_b, diag e^{logvar_b})` over the next state; `M` draws from each make the set's
//! `M·B` next states `ŝ^{bm}`, with rewards `r(ŝ_t, a_t, ŝ^{bm})` and terminal flags
//! `done(ŝ^{bm})` from the task's own functions. The rollout continues from one of the `M·B`
//! next states chosen uniformly, and stops after choosing a terminal one. Actions come either
//! from the replay buffer (the real sequences `a_{t:t+H−1}` the meta step needs) or from the
//! explore policy π_e (the policy at temperature factor `λ_e`).

use rand::Rng;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

use super::model::DynamicsModel;
use super::sac::Sac;
use crate::env::Task;
use crate::nn::PredictScratch;

/// Transition sets in flat arrays, one row per set (IPC-ready: every field is a `[f32]` or
/// `[u32]` of a fixed width per set).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransitionSets {
    /// State width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Samples per set, `M·B`.
    pub samples: usize,
    /// `ŝ` of every set (`obs × sets`).
    pub states: Vec<f32>,
    /// `a` in `[−1, 1]` (`act × sets`).
    pub actions: Vec<f32>,
    /// `r̂^{bm}` (`M·B × sets`; sample `k = b·M + m`).
    pub rewards: Vec<f32>,
    /// `ŝ^{bm}` (`obs × M·B × sets`).
    pub next_states: Vec<f32>,
    /// `done(ŝ^{bm})` as 1 / 0 (`M·B × sets`).
    pub terminals: Vec<f32>,
    /// Which rollout of its batch the set belongs to.
    pub rollout: Vec<u32>,
    /// Depth `h` of the set in its rollout (0 for the real start state).
    pub depth: Vec<u32>,
    /// The weight network's input `[ŝ, a, std(r̂), std(ŝ') per dimension]`
    /// (`feature_dim × sets`).
    pub features: Vec<f32>,
}

impl TransitionSets {
    /// Width of a feature row: `2·obs + act + 1`.
    pub fn feature_dim(obs_dim: usize, act_dim: usize) -> usize {
        2 * obs_dim + act_dim + 1
    }

    /// Number of sets.
    pub fn len(&self) -> usize {
        self.rollout.len()
    }

    /// Whether there is no set.
    pub fn is_empty(&self) -> bool {
        self.rollout.is_empty()
    }

    fn reset(&mut self, obs_dim: usize, act_dim: usize, samples: usize) {
        self.obs_dim = obs_dim;
        self.act_dim = act_dim;
        self.samples = samples;
        for v in [
            &mut self.states,
            &mut self.actions,
            &mut self.rewards,
            &mut self.next_states,
            &mut self.terminals,
            &mut self.features,
        ] {
            v.clear();
        }
        self.rollout.clear();
        self.depth.clear();
    }
}

/// Where a rollout's actions come from.
pub enum Actions<'a> {
    /// Real sequences: rollout `k`, step `h` at `(k·H + h)·act` (a replay `SequenceBatch`).
    Replayed(&'a [f32]),
    /// The explore policy π_e: SAC's policy with the pre-tanh std scaled by `√temperature`.
    Explore {
        /// The learner whose policy acts.
        sac: &'a mut Sac<f32>,
        /// `λ_e`.
        temperature: f32,
    },
}

/// What every rollout of one imagination shares (MBPO's branched rollouts from real states,
/// PETS' trajectory sampling over the ensemble's members).
#[derive(Clone, Copy)]
pub struct Rollouts<'a> {
    /// The ensemble.
    pub model: &'a DynamicsModel,
    /// The task whose reward and termination functions score each imagined step.
    pub task: &'a dyn Task,
    /// `H`: steps per rollout at most.
    pub horizon: usize,
    /// `M`: draws from every member per start state and step.
    pub per_member: usize,
}

/// Reusable buffers of [`Imaginer::rollout`].
#[derive(Debug, Default)]
pub struct Imaginer {
    current: Vec<f32>,
    active: Vec<usize>,
    x: Vec<f32>,
    xs: Vec<f32>,
    step_actions: Vec<f32>,
    mean: Vec<Vec<f32>>,
    logvar: Vec<Vec<f32>>,
    predict: PredictScratch<f32>,
    raw: Vec<f32>,
    s64: Vec<f64>,
    a64: Vec<f64>,
    next64: Vec<f64>,
    rewards: Vec<f64>,
}

impl Imaginer {
    /// Rolls out `starts.len() / obs` rollouts of `with` for up to `horizon` steps with
    /// `per_member` draws from every member, appending one set per imagined step to `out`
    /// (cleared first). Draws come from `rng`.
    pub fn rollout(
        &mut self,
        with: Rollouts<'_>,
        starts: &[f32],
        mut actions: Actions<'_>,
        rng: &mut dyn Rng,
        out: &mut TransitionSets,
    ) {
        let Rollouts { model, task, horizon, per_member } = with;
        let spec = task.spec();
        let (obs, act) = (spec.obs_dim, spec.act_dim);
        let members = model.ensemble.members();
        let samples = members * per_member;
        let rollouts = starts.len() / obs;
        out.reset(obs, act, samples);
        self.current.clear();
        self.current.extend_from_slice(starts);
        self.active.clear();
        self.active.extend(0..rollouts);
        self.mean.resize_with(members, Vec::new);
        self.logvar.resize_with(members, Vec::new);
        self.s64.resize(obs, 0.0);
        self.a64.resize(act, 0.0);
        self.next64.resize(obs, 0.0);
        for h in 0..horizon {
            let n = self.active.len();
            if n == 0 {
                break;
            }
            self.actions_at(&mut actions, h, horizon, obs, act, rng);
            self.x.clear();
            for (i, &k) in self.active.iter().enumerate() {
                self.x.extend_from_slice(&self.current[k * obs..(k + 1) * obs]);
                self.x.extend_from_slice(&self.step_actions[i * act..(i + 1) * act]);
            }
            for b in 0..members {
                self.mean[b].resize(obs * n, 0.0);
                self.logvar[b].resize(obs * n, 0.0);
                let (mean, logvar) = (&mut self.mean[b], &mut self.logvar[b]);
                model.predict_member(
                    b,
                    &self.x,
                    n,
                    &mut self.xs,
                    mean,
                    logvar,
                    &mut self.predict,
                    &mut self.raw,
                );
            }
            let mut still = 0;
            for i in 0..n {
                let k = self.active[i];
                let (state, action) = (i * (obs + act), i * (obs + act) + obs);
                let terminal = self.push_set(task, k, h, per_member, i, state, action, rng, out);
                if !terminal {
                    self.active[still] = k;
                    still += 1;
                }
            }
            self.active.truncate(still);
        }
    }

    /// The actions of the active rollouts at depth `h` into `step_actions` (`act × n`).
    fn actions_at(
        &mut self,
        actions: &mut Actions<'_>,
        h: usize,
        horizon: usize,
        obs: usize,
        act: usize,
        rng: &mut dyn Rng,
    ) {
        let n = self.active.len();
        self.step_actions.resize(act * n, 0.0);
        match actions {
            Actions::Replayed(seq) => {
                for (i, &k) in self.active.iter().enumerate() {
                    let from = (k * horizon + h) * act;
                    self.step_actions[i * act..(i + 1) * act]
                        .copy_from_slice(&seq[from..from + act]);
                }
            }
            Actions::Explore { sac, temperature } => {
                self.xs.clear();
                for &k in &self.active {
                    self.xs.extend_from_slice(&self.current[k * obs..(k + 1) * obs]);
                }
                sac.act(&self.xs, n, Some(rng), *temperature, &mut self.step_actions);
            }
        }
    }

    /// Samples the set of active row `i` (rollout `k`, depth `h`), appends it to `out`, moves
    /// the rollout to a uniformly chosen next state; returns whether that state is terminal.
    #[allow(clippy::too_many_arguments)]
    fn push_set(
        &mut self,
        task: &dyn Task,
        k: usize,
        h: usize,
        per_member: usize,
        i: usize,
        state: usize,
        action: usize,
        rng: &mut dyn Rng,
        out: &mut TransitionSets,
    ) -> bool {
        let spec = task.spec();
        let (obs, act, samples) = (spec.obs_dim, spec.act_dim, out.samples);
        let s = &self.x[state..state + obs];
        let a = &self.x[action..action + act];
        out.states.extend_from_slice(s);
        out.actions.extend_from_slice(a);
        out.rollout.push(k as u32);
        out.depth.push(h as u32);
        for (d, &v) in self.s64.iter_mut().zip(s) {
            *d = f64::from(v);
        }
        spec.action_from_unit(a, &mut self.a64);
        let first_next = out.next_states.len();
        self.rewards.clear();
        for b in 0..self.mean.len() {
            let (mean, logvar) =
                (&self.mean[b][i * obs..(i + 1) * obs], &self.logvar[b][i * obs..(i + 1) * obs]);
            for _ in 0..per_member {
                for j in 0..obs {
                    let z: f32 = StandardNormal.sample(rng);
                    let next = s[j] + mean[j] + (0.5 * logvar[j]).exp() * z;
                    out.next_states.push(next);
                    self.next64[j] = f64::from(next);
                }
                let reward = task.reward(&self.s64, &self.a64, &self.next64);
                self.rewards.push(reward);
                out.rewards.push(reward as f32);
                out.terminals.push(f32::from(u8::from(task.is_terminal(&self.next64))));
            }
        }
        // Features: [ŝ, a, std of the M·B rewards, per-dimension std of the next states].
        out.features.extend_from_slice(s);
        out.features.extend_from_slice(a);
        out.features.push(population_std(self.rewards.iter().copied()) as f32);
        let nexts = &out.next_states[first_next..];
        for j in 0..obs {
            let column = (0..samples).map(|q| f64::from(nexts[q * obs + j]));
            out.features.push(population_std(column) as f32);
        }
        let chosen = rng.random_range(0..samples);
        let from = first_next + chosen * obs;
        self.current[k * obs..(k + 1) * obs].copy_from_slice(&out.next_states[from..from + obs]);
        out.terminals[out.terminals.len() - samples + chosen] > 0.5
    }
}

/// `sqrt(mean((x − mean x)²))`, two-pass in f64.
fn population_std(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let (n, sum) = values.clone().fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n == 0 {
        return 0.0;
    }
    let mean = sum / n as f64;
    (values.map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt()
}
