//! The dynamics model of PE-SAC and ReW-PE-SAC (docs/design.md §3, §5): a bootstrapped ensemble of
//! `B` Gaussian MLPs on standardised `[s, a]` predicting `Δs = s' − s`.
//!
//! [`DynamicsModel::fit`] refits on all real data: a shuffled holdout split (a fraction, at
//! most `max_holdout` transitions), one bootstrap resample of the rest per member (`N` draws
//! with replacement, redrawn at every fit, so it grows with the buffer), minibatch epochs of
//! the NLL `mean((μ − y)² e^{−logvar}) + mean(logvar)` plus the bound penalty
//! `c (Σ max − Σ min)` with per-layer L2 weight decay, early stopping when no member improved
//! its holdout MSE by `improvement` (relative) for `patience` epochs, each member restored to
//! its best epoch, and the `elites` best members ranked.

mod standardizer;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::Rng;
use rand::RngExt;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

pub use standardizer::Standardizer;

use crate::config::ModelConfig;

use crate::nn::{
    Activation, Adam, AdamConfig, Ensemble, GaussianCache, GaussianMlp, Init, PredictScratch,
    WeightDecay, gaussian_nll, with_gemm_threads,
};
use crate::par;
use crate::replay::ReplayBuffer;

/// Inputs `[s, a]` and targets `Δs` of every real transition, row-major per sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelData {
    /// `[s, a]`, `(obs + act) × n`.
    pub inputs: Vec<f32>,
    /// `s' − s`, `obs × n`.
    pub targets: Vec<f32>,
}

impl ModelData {
    /// Every transition of `replay`, oldest first.
    pub fn from_replay(replay: &ReplayBuffer) -> Self {
        let (o, a) = (replay.obs_dim(), replay.act_dim());
        let mut data = Self {
            inputs: Vec::with_capacity(replay.len() * (o + a)),
            targets: Vec::with_capacity(replay.len() * o),
        };
        for i in 0..replay.len() {
            let t = replay.get(i);
            data.inputs.extend_from_slice(t.obs);
            data.inputs.extend_from_slice(t.action);
            data.targets.extend(t.next_obs.iter().zip(t.obs).map(|(n, s)| n - s));
        }
        data
    }

    /// Number of transitions.
    pub fn len(&self, obs_dim: usize) -> usize {
        self.targets.len() / obs_dim.max(1)
    }
}

/// One bootstrap resample of `rows` per member: `rows.len()` draws with replacement each.
pub fn bootstrap(rows: &[usize], members: usize, rng: &mut dyn Rng) -> Vec<Vec<usize>> {
    (0..members)
        .map(|_| (0..rows.len()).map(|_| rows[rng.random_range(0..rows.len())]).collect())
        .collect()
}

/// What one fit measured (a row of `metrics/model.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Training transitions (before bootstrapping).
    pub train_size: usize,
    /// Holdout transitions.
    pub holdout_size: usize,
    /// Epochs run.
    pub epochs: usize,
    /// Best holdout MSE of every member (the epoch it was restored to).
    pub holdout_mse: Vec<f64>,
    /// Holdout NLL of every member at that epoch.
    pub holdout_nll: Vec<f64>,
    /// Members ranked best first, the first `elites` of them.
    pub elites: Vec<usize>,
    /// Wall-clock seconds of the fit.
    pub wall_s: f64,
}

/// What a checkpoint holds of a [`DynamicsModel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    /// All members' parameters.
    pub params: Vec<f32>,
    /// Standardisation of `[s, a]`.
    pub input_norm: Standardizer,
    /// The elite members, best first.
    pub elites: Vec<usize>,
    /// Every member's Adam moments and step count.
    pub adams: Vec<Adam<f32>>,
}

/// The ensemble, its input standardisation, optimiser and elite members.
#[derive(Debug, Clone)]
pub struct DynamicsModel {
    /// The `B` members.
    pub ensemble: Ensemble,
    /// All members' parameters.
    pub params: Vec<f32>,
    /// Standardisation of `[s, a]`.
    pub input_norm: Standardizer,
    /// The elite members, best first.
    pub elites: Vec<usize>,
    obs_dim: usize,
    act_dim: usize,
    /// Train and evaluate the members on two cores ([`each_member`]; same results).
    parallel: bool,
    lanes: Vec<MemberLane>,
}

/// One member's optimiser and buffers: members share nothing, so they train concurrently.
#[derive(Debug, Clone)]
struct MemberLane {
    adam: Adam<f32>,
    cache: GaussianCache<f32>,
    x: Vec<f32>,
    y: Vec<f32>,
    d_mean: Vec<f32>,
    d_logvar: Vec<f32>,
    grad: Vec<f32>,
    predict: PredictScratch<f32>,
    raw: Vec<f32>,
    mean: Vec<f32>,
    logvar: Vec<f32>,
    /// Holdout MSE and NLL of the last evaluation.
    holdout: (f64, f64),
}

/// Runs `f(b, θ_b, lane_b)` for every member `b`, where `θ_b` is member `b`'s slice of
/// `params` (one slice per lane, back to back): in turn, or if `parallel` on two cores — half
/// the members on the [`par`] helper thread and half on this one, then an odd one out with its
/// products and Adam step split over both (`with_gemm_threads(2)`), so 7 members take about
/// 3.5 member steps of time rather than 4. Every schedule computes the same numbers: members
/// are independent, and a split product equals the unsplit one bit for bit. Nothing is
/// allocated. (Rayon's workers keep spinning after a parallel loop and would take the core
/// the split step needs.)
pub fn each_member<L: Send>(
    parallel: bool,
    params: &mut [f32],
    lanes: &mut [L],
    f: impl Fn(usize, &mut [f32], &mut L) + Sync,
) {
    let per = params.len() / lanes.len().max(1);
    let run = |first: usize, params: &mut [f32], lanes: &mut [L]| {
        for (k, (p, lane)) in params.chunks_mut(per).zip(lanes).enumerate() {
            f(first + k, p, lane);
        }
    };
    if !parallel {
        return run(0, params, lanes);
    }
    let (half, pairs) = (lanes.len() / 2, lanes.len() / 2 * 2);
    let (params, p_odd) = params.split_at_mut(pairs * per);
    let (lanes, l_odd) = lanes.split_at_mut(pairs);
    let (p_left, p_right) = params.split_at_mut(half * per);
    let (l_left, l_right) = lanes.split_at_mut(half);
    par::join(|| run(0, p_left, l_left), || run(half, p_right, l_right));
    if let Some(last) = l_odd.first_mut() {
        with_gemm_threads(2, || f(pairs, p_odd, last));
    }
}

impl DynamicsModel {
    /// A fresh ensemble for `obs_dim`-wide states and `act_dim` actions.
    pub fn new(obs_dim: usize, act_dim: usize, config: &ModelConfig, rng: &mut dyn Rng) -> Self {
        let member = GaussianMlp::new(obs_dim + act_dim, &config.hidden, obs_dim, Activation::Silu);
        let ensemble = Ensemble::new(member, config.members);
        let mut params = vec![0.0; ensemble.num_params()];
        ensemble.init(&mut params, Init::XavierUniform, rng);
        let decay = &config.weight_decay;
        let member = ensemble.member();
        let lanes = (0..config.members)
            .map(|_| MemberLane {
                adam: Adam::new(
                    AdamConfig { lr: config.lr, ..AdamConfig::default() },
                    member.num_params(),
                )
                .with_layer_decay(member.layout(), 0, |layer| {
                    decay.get(layer).map(|&l| WeightDecay::L2(l))
                }),
                cache: GaussianCache::default(),
                x: Vec::new(),
                y: Vec::new(),
                d_mean: Vec::new(),
                d_logvar: Vec::new(),
                grad: vec![0.0; member.num_params()],
                predict: PredictScratch::default(),
                raw: Vec::new(),
                mean: Vec::new(),
                logvar: Vec::new(),
                holdout: (f64::NAN, f64::NAN),
            })
            .collect();
        Self {
            ensemble,
            params,
            input_norm: Standardizer::identity(obs_dim + act_dim),
            elites: (0..config.elites).collect(),
            obs_dim,
            act_dim,
            parallel: config.threads > 1,
            lanes,
        }
    }

    /// The checkpointed part.
    pub fn state(&self) -> ModelState {
        ModelState {
            params: self.params.clone(),
            input_norm: self.input_norm.clone(),
            elites: self.elites.clone(),
            adams: self.lanes.iter().map(|l| l.adam.clone()).collect(),
        }
    }

    /// Continues from a saved state of a model of the same shape.
    pub fn restore(&mut self, state: ModelState) -> Result<(), String> {
        if state.params.len() != self.params.len()
            || state.input_norm.mean.len() != self.in_dim()
            || state.adams.len() != self.lanes.len()
        {
            return Err(format!(
                "the saved model has {} parameters on {} inputs; this config's has {} on {}",
                state.params.len(),
                state.input_norm.mean.len(),
                self.params.len(),
                self.in_dim()
            ));
        }
        self.params = state.params;
        self.input_norm = state.input_norm;
        self.elites = state.elites;
        for (lane, adam) in self.lanes.iter_mut().zip(state.adams) {
            lane.adam = adam;
        }
        Ok(())
    }

    /// All members' parameters.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// State width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Width of `[s, a]`.
    pub fn in_dim(&self) -> usize {
        self.obs_dim + self.act_dim
    }

    /// Refits on `data` (see the module docs); the holdout split, bootstraps and minibatch
    /// order come from `rng`.
    pub fn fit(&mut self, data: &ModelData, config: &ModelConfig, rng: &mut dyn Rng) -> FitReport {
        let never = AtomicBool::new(false);
        let report = self.fit_unless_stopped(data, config, rng, &never);
        report.unwrap_or_else(|| unreachable!("a fit that nothing stops runs to its end"))
    }

    /// [`DynamicsModel::fit`], given up (`None`) as soon as `stop` is raised, minibatch by minibatch:
    /// a fit on a large buffer takes minutes, longer than a process has to stop. The model is
    /// then half fitted, for a process that will not save it.
    pub fn fit_unless_stopped(
        &mut self,
        data: &ModelData,
        config: &ModelConfig,
        rng: &mut dyn Rng,
        stop: &AtomicBool,
    ) -> Option<FitReport> {
        let started = Instant::now();
        let (in_dim, d, members) = (self.in_dim(), self.obs_dim, config.members);
        let n = data.len(d);
        if n == 0 {
            // Nothing to fit: the model stays as it is.
            return Some(FitReport {
                train_size: 0,
                holdout_size: 0,
                epochs: 0,
                holdout_mse: vec![f64::NAN; members],
                holdout_nll: vec![f64::NAN; members],
                elites: self.elites.clone(),
                wall_s: 0.0,
            });
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(rng);
        let holdout_size =
            ((n as f64 * config.holdout_ratio) as usize).min(config.max_holdout).min(n - n.min(1));
        let (holdout, train) = order.split_at(holdout_size);
        let gather = |rows: &[usize], src: &[f32], width: usize| -> Vec<f32> {
            rows.iter().flat_map(|&r| src[r * width..(r + 1) * width].iter().copied()).collect()
        };
        self.input_norm.fit(&gather(train, &data.inputs, in_dim), in_dim);
        let mut inputs = vec![0.0; data.inputs.len()];
        self.input_norm.apply(&data.inputs, &mut inputs);
        let holdout_x = gather(holdout, &inputs, in_dim);
        let holdout_y = gather(holdout, &data.targets, d);

        let mut boots = bootstrap(train, members, rng);
        let mut best = vec![f64::INFINITY; members];
        let mut best_nll = vec![f64::NAN; members];
        let mut best_params = self.params.clone();
        let (mut epochs, mut since_improved) = (0, 0);
        while epochs < config.max_epochs && since_improved < config.patience {
            for boot in &mut boots {
                boot.shuffle(rng);
            }
            self.epoch(&boots, &inputs, &data.targets, config, stop);
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            epochs += 1;
            let (mse, nll) = self.evaluate(&holdout_x, &holdout_y);
            let mut improved = false;
            for b in 0..members {
                // The first epoch always improves; without a holdout (NaN) every epoch does,
                // and the fit runs `max_epochs`.
                let better = mse[b].is_nan()
                    || best[b].is_infinite()
                    || (best[b] - mse[b]) / best[b] > config.improvement;
                if better {
                    improved = true;
                    best[b] = mse[b];
                    best_nll[b] = nll[b];
                    let r = self.ensemble.range(b);
                    best_params[r.clone()].copy_from_slice(&self.params[r]);
                }
            }
            since_improved = if improved { 0 } else { since_improved + 1 };
        }
        self.params.copy_from_slice(&best_params);
        let mut ranked: Vec<usize> = (0..members).collect();
        ranked.sort_by(|&a, &b| best[a].total_cmp(&best[b]));
        self.elites = ranked[..config.elites].to_vec();
        Some(FitReport {
            train_size: train.len(),
            holdout_size,
            epochs,
            holdout_mse: best,
            holdout_nll: best_nll,
            elites: self.elites.clone(),
            wall_s: started.elapsed().as_secs_f64(),
        })
    }

    /// One pass over every member's bootstrap sample in minibatches (the last, shorter one
    /// is kept); each member steps on its own minibatches with its own Adam. Member by member:
    /// the members are independent, so the order changes no number, and a member's
    /// parameters and moments stay in cache from one of its steps to the next (measured: a
    /// step 5–10 % faster than taking the members in turn on each minibatch).
    fn epoch(
        &mut self,
        boots: &[Vec<usize>],
        inputs: &[f32],
        targets: &[f32],
        config: &ModelConfig,
        stop: &AtomicBool,
    ) {
        let (in_dim, d) = (self.in_dim(), self.obs_dim);
        let member = self.ensemble.member();
        let penalty = config.bound_penalty as f32;
        each_member(self.parallel, &mut self.params, &mut self.lanes, |b, p, lane| {
            let boot = &boots[b];
            for batch in boot.chunks(config.batch_size) {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let rows = batch.len();
                lane.x.clear();
                lane.y.clear();
                for &r in batch {
                    lane.x.extend_from_slice(&inputs[r * in_dim..(r + 1) * in_dim]);
                    lane.y.extend_from_slice(&targets[r * d..(r + 1) * d]);
                }
                member.forward(p, &lane.x, rows, &mut lane.cache);
                lane.d_mean.resize(d * rows, 0.0);
                lane.d_logvar.resize(d * rows, 0.0);
                let c = &lane.cache;
                gaussian_nll(&c.mean, &c.logvar, &lane.y, &mut lane.d_mean, &mut lane.d_logvar);
                let d = (&lane.d_mean[..], &lane.d_logvar[..]);
                member.backward_step(
                    p,
                    &mut lane.cache,
                    d,
                    penalty,
                    &mut lane.grad,
                    &mut lane.adam,
                );
            }
        });
    }

    /// Holdout MSE (mean over rows and dimensions) and NLL of every member.
    fn evaluate(&mut self, x: &[f32], y: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let (d, members) = (self.obs_dim, self.ensemble.members());
        let n = y.len() / d;
        if n == 0 {
            return (vec![f64::NAN; members], vec![f64::NAN; members]);
        }
        let member = self.ensemble.member();
        each_member(self.parallel, &mut self.params, &mut self.lanes, |_, p, lane| {
            lane.mean.resize(d * n, 0.0);
            lane.logvar.resize(d * n, 0.0);
            member.predict(
                p,
                x,
                n,
                &mut lane.mean,
                &mut lane.logvar,
                &mut lane.predict,
                &mut lane.raw,
            );
            let (mut se, mut nl) = (0.0f64, 0.0f64);
            for ((&m, &lv), &t) in lane.mean.iter().zip(&lane.logvar).zip(y) {
                let e = f64::from(m - t);
                se += e * e;
                nl += e * e * f64::from(-lv).exp() + f64::from(lv);
            }
            lane.holdout = (se / (d * n) as f64, nl / (d * n) as f64);
        });
        self.lanes.iter().map(|lane| lane.holdout).unzip()
    }

    /// Mean and log-variance of `Δs` from member `b` for `n` raw inputs `[s, a]` (`x`), into
    /// `mean` / `logvar` (`obs × n`); `xs` holds the standardised inputs.
    #[allow(clippy::too_many_arguments)]
    pub fn predict_member(
        &self,
        b: usize,
        x: &[f32],
        n: usize,
        xs: &mut Vec<f32>,
        mean: &mut [f32],
        logvar: &mut [f32],
        scratch: &mut PredictScratch<f32>,
        raw: &mut Vec<f32>,
    ) {
        xs.resize(x.len(), 0.0);
        self.input_norm.apply(x, xs);
        let p = &self.params[self.ensemble.range(b)];
        self.ensemble.member().predict(p, xs, n, mean, logvar, scratch, raw);
    }
}
