//! The run configuration: every knob of a run, grouped by the part of the system that reads it.
//! Defaults are docs/design.md §5; the presets in `deploy/configs/` override them.

use serde::{Deserialize, Serialize};

/// A whole run's configuration, as written (fully resolved) to `RUN_DIR/config.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// What runs: algorithm, task, seed, length.
    pub run: RunConfig,
    /// The SAC learner (also the inner learner of PE-SAC and ReW-PE-SAC).
    pub sac: SacConfig,
    /// The replay buffer of real transitions.
    pub replay: ReplayConfig,
    /// The dynamics model (PE-SAC, ReW-PE-SAC).
    pub model: ModelConfig,
    /// Imaginary transition sets and the updates on them (PE-SAC, ReW-PE-SAC).
    pub imagine: ImagineConfig,
    /// The weight network and its meta step (ReW-PE-SAC).
    pub reweight: ReweightConfig,
    /// Periodic deterministic evaluation.
    pub eval: EvalConfig,
    /// Checkpoints.
    pub checkpoint: CheckpointConfig,
    /// Metrics rows and the progress line.
    pub log: LogConfig,
    /// Actors, and how the pipeline's processes keep in step.
    pub pipeline: PipelineConfig,
}

/// Which algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Soft actor–critic on real data only.
    Sac,
    /// SAC on imaginary transition sets of a probabilistic ensemble, every weight 1.
    PeSac,
    /// PE-SAC with learned weights of the transition sets (the paper's method).
    RewPeSac,
}

impl Algo {
    /// The name used on the command line and in configs.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::PeSac => "pe-sac",
            Algo::RewPeSac => "rew-pe-sac",
        }
    }

    /// Whether it learns a model (PE-SAC, ReW-PE-SAC), and so takes a preset's
    /// [`MODEL_BASED`](super::MODEL_BASED) defaults.
    pub fn is_model_based(self) -> bool {
        self != Algo::Sac
    }
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The algorithm.
    pub algo: Algo,
    /// Task name (`rewsac tasks` lists them).
    pub task: String,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// Environment steps to train for.
    pub steps: u64,
}

/// `[sac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of the critics and the policy (ReLU).
    pub hidden: Vec<usize>,
    /// Adam learning rate of critics, policy and temperature.
    pub lr: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount γ.
    pub gamma: f64,
    /// Polyak factor τ of the target critics.
    pub tau: f64,
    /// Initial temperature α.
    pub init_alpha: f64,
    /// Target entropy is `−target_entropy_scale · |A|`.
    pub target_entropy_scale: f64,
    /// Env steps with uniform random actions before learning starts.
    pub random_steps: u64,
    /// Gradient updates per env step once learning has started.
    pub updates_per_step: usize,
    /// ε of the policy's squashing correction `log(1 − tanh² u + ε)`: 1e-6 as Stable-Baselines3
    /// and CleanRL, 0 for the exact `log(1 − tanh² u)`.
    pub squash_epsilon: f64,
    /// Threads of one update, 1 or 2: with 2 the twin critics of every pass run at once and
    /// the policy's products are split by columns (the arithmetic, and so every result, is the
    /// same as with 1). Was `critic_threads`, which old configs may still name.
    #[serde(alias = "critic_threads")]
    pub threads: usize,
}

/// `[model]`: the bootstrapped ensemble (docs/design.md §3, §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Ensemble members `B`.
    pub members: usize,
    /// Elite members kept for imagination.
    pub elites: usize,
    /// Hidden widths (SiLU).
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay per layer (one per linear layer: hidden layers, then the output).
    pub weight_decay: Vec<f64>,
    /// Minibatch size per member.
    pub batch_size: usize,
    /// Fraction of the real data held out for early stopping.
    pub holdout_ratio: f64,
    /// At most this many holdout transitions.
    pub max_holdout: usize,
    /// Stop after this many epochs without a member improving.
    pub patience: usize,
    /// Relative holdout-MSE improvement that counts.
    pub improvement: f64,
    /// Upper bound on the epochs of one fit.
    pub max_epochs: usize,
    /// Coefficient `c` of the log-variance bound penalty `c (Σ max − Σ min)`.
    pub bound_penalty: f64,
    /// Env steps between refits.
    pub train_every: u64,
    /// Threads training and evaluating the members (1 or 2; the results do not depend on it).
    pub threads: usize,
}

/// `[imagine]`: transition sets, the imaginary pool and the updates on it (docs/design.md §3, §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImagineConfig {
    /// Draws `M` from every member per set (a set holds `M·B` transitions).
    pub samples_per_member: usize,
    /// Rollout length `H`.
    pub horizon: usize,
    /// Rollouts `N_t` from real start states per env step, with the explore policy.
    pub rollouts: usize,
    /// `λ_e`: π_e is the policy at temperature `λ_e·α` (pre-tanh std scaled by `√λ_e`).
    pub explore_temperature: f64,
    /// Iterations whose sets the pool keeps.
    pub retain: usize,
    /// SAC updates `K` on imaginary minibatches per env step.
    pub updates_per_step: usize,
    /// SAC updates on real minibatches per env step.
    pub real_updates_per_step: usize,
}

/// `[reweight]`: the weight network and its meta step (ReW-PE-SAC; docs/design.md §3, §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReweightConfig {
    /// Learn the weights. `false` skips the meta step and fixes every weight at 1: PE-SAC,
    /// exactly (a test checks it).
    pub learn: bool,
    /// Hidden units of the GRU.
    pub gru_hidden: usize,
    /// Initial bias of the last layer: every weight starts near `σ(last_bias)`.
    pub last_bias: f64,
    /// How `θ_w` is stepped along `∇J_meta`: `sgd` is Algorithm 1's `θ_w ← θ_w − μ_w ∇J_meta`,
    /// `adam` rescales each coordinate by its running gradient moments.
    pub optimizer: WeightOptimizer,
    /// `μ_w`: the learning rate of `θ_w` (Adam's or SGD's).
    pub lr: f64,
    /// `μ`: the inner step `θ' = θ − μ ∇…` of Eq. 1 (the paper's SAC learning rate).
    pub inner_lr: f64,
    /// `N_e`: rollouts along real action sequences per meta step.
    pub meta_rollouts: usize,
    /// `N_v`: real transitions of `J_meta`.
    pub meta_batch: usize,
    /// Env steps between meta steps.
    pub meta_every: u64,
    /// Divide each imaginary minibatch's weights by their mean before the SAC update (not in
    /// the meta step). docs/design.md §3's loss is `(1/n) Σ w J` (`false`); with `true` only the
    /// relative weights act, and the balance of imaginary and real updates in the shared Adam
    /// stays PE-SAC's however low the weights fall.
    pub normalize_weights: bool,
    /// `λ_e` of the probe sets whose median weights `metrics/probes.jsonl` records (the
    /// paper's Figure 4: 0.1, 1, 3, 10, 30, 100); empty: no probes.
    pub probe_temperatures: Vec<f64>,
    /// Rollouts per probe temperature.
    pub probe_rollouts: usize,
    /// Env steps between probes.
    pub probe_every: u64,
}

/// The optimiser of the weight network's parameters `θ_w` (`reweight.optimizer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightOptimizer {
    /// Adam with learning rate `μ_w`: every coordinate moves by about `μ_w` a step, however
    /// small its gradient.
    Adam,
    /// Plain gradient descent, Algorithm 1's `θ_w ← θ_w − μ_w ∇_{θ_w} J_meta`: the step
    /// shrinks with the meta-gradient.
    Sgd,
}

impl WeightOptimizer {
    /// The name used in configs.
    pub fn name(self) -> &'static str {
        match self {
            WeightOptimizer::Adam => "adam",
            WeightOptimizer::Sgd => "sgd",
        }
    }
}

/// `[replay]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// Transitions kept (the oldest are overwritten).
    pub capacity: usize,
}

/// `[eval]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Env steps between evaluations (and one at the end).
    pub every: u64,
    /// Episodes per evaluation (deterministic policy `tanh μ`).
    pub episodes: usize,
}

/// `[checkpoint]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Env steps between checkpoints (and one at the end).
    pub every: u64,
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// Env steps between rows of `metrics/train.jsonl`.
    pub train_every: u64,
}

/// How the pipeline's processes keep in step with each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PipelineMode {
    /// Lockstep Algorithm 1: bit-identical to the single-process trainer.
    Sync,
    /// Every process goes on with the newest inputs no older than `max_staleness` iterations;
    /// actors never wait for the learner.
    Async,
}

/// `[pipeline]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    /// Actors, each with its own task instance (the single-process trainer steps as many, in
    /// id order, so that a `sync` pipeline run is the same run).
    pub actors: usize,
    /// Env steps each actor takes per iteration. Every per-step quantity (`K` updates, `N_t`
    /// rollouts, SAC's updates) is per env step, so an iteration of `actors · steps_per_actor`
    /// env steps runs that many times as many.
    pub steps_per_actor: u64,
    /// `sync` or `async`.
    pub mode: PipelineMode,
    /// In `async` mode: how many iterations old an input may be (0 in `sync` mode).
    pub max_staleness: u64,
    /// Seconds a process waits for a peer before declaring it dead (a model refit of the
    /// paper preset can take minutes).
    pub deadline_s: f64,
}

impl PipelineConfig {
    /// Env steps of one iteration: `actors · steps_per_actor`.
    pub fn steps_per_iteration(&self) -> u64 {
        self.actors as u64 * self.steps_per_actor
    }
}
