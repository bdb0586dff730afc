//! The memory a run will take, from its config and its task's sizes, and the check of it
//! against what the machine gives, made before anything is allocated: a size that cannot fit
//! is one clear error naming the key to change, never an allocator abort.
//!
//! Two amounts are checked. What the run *touches* (the replay rows it will fill, the
//! imaginary pool, the networks with their gradients and Adam moments, the ensemble's fit data,
//! minibatch activations) must fit in the memory available now (`MemAvailable`, and the
//! cgroup's limit when one is set). What it *allocates up front* (every array at full size,
//! the replay buffer at `replay.capacity` even when the run is shorter) must fit in what the
//! kernel would lend at all (`MemTotal + SwapTotal`). The estimate counts every array the run
//! keeps; it leaves out allocator slack and code, for which [`BASE_BYTES`] is added per process.

use std::fmt;

use crate::algo::imagine::TransitionSets;
use crate::config::{Algo, Config};

/// Code, MuJoCo's model and data, and the allocator's slack of one process.
pub const BASE_BYTES: u128 = 64 << 20;

/// One part of a footprint.
#[derive(Debug, Clone)]
pub struct Part {
    /// What it is, e.g. "replay buffer".
    pub what: &'static str,
    /// The config key that sizes it most, the one to change when it is too big.
    pub key: &'static str,
    /// Bytes the run will touch.
    pub touched: u128,
    /// Bytes it allocates up front.
    pub allocated: u128,
}

/// The memory of one process of a run.
#[derive(Debug, Clone, Default)]
pub struct Footprint {
    /// Its parts, largest concern first as built.
    pub parts: Vec<Part>,
}

impl Footprint {
    /// Bytes touched, with [`BASE_BYTES`].
    pub fn touched(&self) -> u128 {
        BASE_BYTES + self.parts.iter().map(|p| p.touched).sum::<u128>()
    }

    /// Bytes allocated up front, with [`BASE_BYTES`].
    pub fn allocated(&self) -> u128 {
        BASE_BYTES + self.parts.iter().map(|p| p.allocated).sum::<u128>()
    }

    fn add(&mut self, what: &'static str, key: &'static str, touched: u128, allocated: u128) {
        self.parts.push(Part { what, key, touched, allocated });
    }
}

/// The processes whose memory a footprint describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Holder {
    /// `rewsac train`: every role in one process.
    SingleProcess,
    /// A pipeline actor: its policy.
    Actor,
    /// The pipeline's model-trainer: its replay, the ensemble and one iteration's sets.
    ModelTrainer,
    /// The pipeline's weight-meta: its replay, SAC's networks and the meta sets.
    WeightMeta,
    /// The pipeline's learner: its replay, SAC and the imaginary pool.
    Learner,
    /// `rewsac eval`: SAC's networks, no replay.
    Evaluator,
}

const F32: u128 = 4;

/// Parameters of an MLP `input → hidden… → output` with biases.
fn mlp(input: usize, hidden: &[usize], output: usize) -> u128 {
    let widths: Vec<u128> = std::iter::once(input)
        .chain(hidden.iter().copied())
        .chain(std::iter::once(output))
        .map(|w| w as u128)
        .collect();
    widths.windows(2).map(|w| (w[0] + 1) * w[1]).sum()
}

/// Bytes of one imagined transition set with `samples` samples.
fn set_bytes(obs: u128, act: u128, samples: u128) -> u128 {
    let feature = TransitionSets::feature_dim(obs as usize, act as usize) as u128;
    F32 * (obs + act + samples * (obs + 2) + feature) + 8
}

/// The memory `holder` of `config`'s run takes, on a task of `obs_dim` and `act_dim`.
pub fn footprint(config: &Config, obs_dim: usize, act_dim: usize, holder: Holder) -> Footprint {
    let (obs, act) = (obs_dim as u128, act_dim as u128);
    let model_based = config.run.algo.is_model_based();
    let reweights = config.run.algo == Algo::RewPeSac;
    let mut f = Footprint::default();
    let policy = mlp(obs_dim, &config.sac.hidden, 2 * act_dim);
    let critic = mlp(obs_dim + act_dim, &config.sac.hidden, 1);
    if holder == Holder::Actor {
        f.add("policy", "sac.hidden", F32 * policy, F32 * policy);
        return f;
    }
    // Parameters, gradients and two Adam moments of the policy and both critics, and the two
    // target critics.
    let nets = F32 * (4 * policy + 2 * 4 * critic + 2 * critic);
    if holder == Holder::Evaluator {
        f.add("SAC networks and Adam state", "sac.hidden", nets, nets);
        return f;
    }
    // Each consumer of real transitions keeps its own buffer.
    let row = F32 * (2 * obs + act + 1) + 2;
    let capacity = config.replay.capacity as u128;
    let filled = capacity.min(u128::from(config.run.steps));
    f.add("replay buffer", "replay.capacity", row * filled, row * capacity);
    let sac_holder = matches!(holder, Holder::SingleProcess | Holder::Learner | Holder::WeightMeta);
    if sac_holder {
        f.add("SAC networks and Adam state", "sac.hidden", nets, nets);
        let width: u128 = config.sac.hidden.iter().map(|&h| h as u128).sum::<u128>() + obs + act;
        // Forward and backward activations of the policy and the twin critics (current and
        // next states) over a minibatch.
        let acts = F32 * 12 * config.sac.batch_size as u128 * width;
        f.add("SAC minibatch activations", "sac.batch_size", acts, acts);
    }
    if !model_based {
        return f;
    }
    let members = config.model.members as u128;
    let samples = config.imagine.samples_per_member as u128 * members;
    let sets = config.imagine.rollouts as u128 * config.imagine.horizon as u128;
    if matches!(holder, Holder::SingleProcess | Holder::ModelTrainer) {
        let member = mlp(obs_dim + act_dim, &config.model.hidden, 2 * (obs_dim + 1));
        let nets = F32 * 4 * members * member;
        f.add("ensemble and Adam state", "model.hidden", nets, nets);
        // The fit's inputs and targets, standardised copies of the replay rows.
        let data = F32 * (2 * obs + act + 1) * filled;
        f.add("ensemble fit data", "replay.capacity", data, data);
        let width: u128 = config.model.hidden.iter().map(|&h| h as u128).sum();
        let acts = F32 * 4 * members * config.model.batch_size as u128 * width;
        f.add("ensemble minibatch activations", "model.batch_size", acts, acts);
        let iteration = sets * set_bytes(obs, act, samples);
        f.add("one iteration's imagined sets", "imagine.rollouts", iteration, iteration);
    }
    if matches!(holder, Holder::SingleProcess | Holder::Learner) {
        let pool = config.imagine.retain as u128 * sets * set_bytes(obs, act, samples);
        f.add("imaginary pool", "imagine.retain", pool, pool);
    }
    if reweights && matches!(holder, Holder::SingleProcess | Holder::WeightMeta | Holder::Learner) {
        let g = config.reweight.gru_hidden as u128;
        let feature = TransitionSets::feature_dim(obs_dim, act_dim) as u128;
        let gru = F32 * 4 * (3 * (feature * g + g * g + 2 * g) + g + 1);
        f.add("weight network and Adam state", "reweight.gru_hidden", gru, gru);
        let meta_sets = config.reweight.meta_rollouts as u128 * config.imagine.horizon as u128;
        let meta = meta_sets * set_bytes(obs, act, samples) * 2;
        f.add("meta sets", "reweight.meta_rollouts", meta, meta);
    }
    f
}

/// What the machine gives: bytes available now and bytes it would lend at all.
#[derive(Debug, Clone, Copy)]
pub struct MachineMemory {
    /// `MemAvailable`, or the cgroup's limit less its usage when that is lower.
    pub available: u128,
    /// `MemTotal + SwapTotal`, or the cgroup's limit when that is lower.
    pub lendable: u128,
    /// Whether a cgroup limit set `available`.
    pub cgroup_limited: bool,
}

impl MachineMemory {
    /// This machine's, from `/proc/meminfo` and the cgroup files (v2, else v1); `None` where
    /// they cannot be read (then nothing is checked).
    pub fn here() -> Option<Self> {
        let info = std::fs::read_to_string("/proc/meminfo").ok()?;
        let kib = |key: &str| -> Option<u128> {
            let line = info.lines().find(|l| l.starts_with(key))?;
            Some(line.split_whitespace().nth(1)?.parse::<u128>().ok()? * 1024)
        };
        let (mut available, mut lendable) =
            (kib("MemAvailable:")?, kib("MemTotal:")? + kib("SwapTotal:").unwrap_or(0));
        let read =
            |p: &str| std::fs::read_to_string(p).ok().and_then(|t| t.trim().parse::<u128>().ok());
        let limit = read("/sys/fs/cgroup/memory.max")
            .map(|max| (max, read("/sys/fs/cgroup/memory.current").unwrap_or(0)))
            .or_else(|| {
                let max = read("/sys/fs/cgroup/memory/memory.limit_in_bytes")?;
                Some((max, read("/sys/fs/cgroup/memory/memory.usage_in_bytes").unwrap_or(0)))
            });
        let mut cgroup_limited = false;
        if let Some((max, used)) = limit.filter(|(max, _)| *max < lendable) {
            lendable = max;
            if max.saturating_sub(used) < available {
                available = max.saturating_sub(used);
                cgroup_limited = true;
            }
        }
        Some(Self { available, lendable, cgroup_limited })
    }
}

/// Why a run does not fit.
#[derive(Debug, Clone)]
pub struct TooBig {
    /// Bytes needed (touched or allocated, whichever did not fit).
    pub needed: u128,
    /// Bytes there are.
    pub have: u128,
    /// What `have` is.
    pub have_what: &'static str,
    /// The parts, largest first.
    pub parts: Vec<(String, u128)>,
    /// The key of the largest part.
    pub key: &'static str,
}

impl fmt::Display for TooBig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> =
            self.parts.iter().take(4).map(|(w, b)| format!("{w} {}", bytes(*b))).collect();
        write!(
            f,
            "the run needs about {} of memory, more than the {} {}: {}; lower `{}`",
            bytes(self.needed),
            bytes(self.have),
            self.have_what,
            parts.join(", "),
            self.key
        )
    }
}

impl std::error::Error for TooBig {}

/// Checks the footprints of a run's processes (`(name, footprint)`, all at once on this
/// machine) against `machine`.
///
/// # Errors
/// [`TooBig`] with the numbers and the key to change.
pub fn check(processes: &[(&str, Footprint)], machine: &MachineMemory) -> Result<(), TooBig> {
    let label = |name: &str, p: &Part| {
        if processes.len() == 1 {
            format!("{} (`{}`)", p.what, p.key)
        } else {
            format!("{name}'s {} (`{}`)", p.what, p.key)
        }
    };
    let mut touched: Vec<(String, u128, &'static str)> = Vec::new();
    let mut allocated: Vec<(String, u128, &'static str)> = Vec::new();
    for (name, f) in processes {
        for p in &f.parts {
            touched.push((label(name, p), p.touched, p.key));
            allocated.push((label(name, p), p.allocated, p.key));
        }
    }
    let base = BASE_BYTES * processes.len() as u128;
    let too_big = |mut parts: Vec<(String, u128, &'static str)>, have: u128, what| {
        let needed = base + parts.iter().map(|p| p.1).sum::<u128>();
        if needed <= have {
            return None;
        }
        parts.sort_by_key(|p| std::cmp::Reverse(p.1));
        let key = parts.first().map_or("replay.capacity", |p| p.2);
        Some(TooBig {
            needed,
            have,
            have_what: what,
            parts: parts.into_iter().map(|(w, b, _)| (w, b)).collect(),
            key,
        })
    };
    let available_what = if machine.cgroup_limited {
        "this cgroup has left (memory.max)"
    } else {
        "available now (MemAvailable)"
    };
    if let Some(e) = too_big(allocated, machine.lendable, "the machine can lend (RAM and swap)") {
        return Err(e);
    }
    match too_big(touched, machine.available, available_what) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// `bytes` for a person: `1.5 GiB`, `12.0 MiB`, `2.1 PiB`.
pub fn bytes(bytes: u128) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} B") } else { format!("{value:.1} {}", UNITS[unit]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Overrides, Preset, resolve};

    fn config(algo: Algo, sets: &[&str]) -> Config {
        let overrides = Overrides {
            algo: Some(algo),
            sets: sets.iter().map(|s| s.to_string()).collect(),
            ..Overrides::default()
        };
        resolve(Preset::Fast, &overrides).unwrap()
    }

    const MACHINE: MachineMemory =
        MachineMemory { available: 16 << 30, lendable: 24 << 30, cgroup_limited: false };

    #[test]
    fn the_pool_is_its_sets_bytes() {
        // SlimHumanoid (obs 45, act 17), M = 1, B = 7, 80 rollouts of 5, 250 iterations kept:
        // 100 000 sets of 2004 bytes and 8 of indices, as a checkpoint of that run measured
        // (about 200 MB of its 222 MB).
        let c = config(Algo::RewPeSac, &[]);
        let f = footprint(&c, 45, 17, Holder::Learner);
        let pool = f.parts.iter().find(|p| p.what == "imaginary pool").unwrap();
        assert_eq!(pool.touched, 250 * 80 * 5 * (4 * (45 + 17 + 7 * 47 + 108) + 8));
    }

    #[test]
    fn absurd_sizes_are_refused_with_their_key() {
        let huge = config(Algo::Sac, &["replay.capacity=1000000000000"]);
        let err = check(&[("train", footprint(&huge, 17, 6, Holder::SingleProcess))], &MACHINE)
            .unwrap_err();
        assert_eq!(err.key, "replay.capacity", "{err}");
        assert!(err.to_string().contains("RAM and swap"), "{err}");
        let wide = config(Algo::Sac, &["sac.hidden=[100000000, 100000000]"]);
        let err = check(&[("train", footprint(&wide, 17, 6, Holder::SingleProcess))], &MACHINE)
            .unwrap_err();
        assert_eq!(err.key, "sac.hidden", "{err}");
        let fine = config(Algo::RewPeSac, &[]);
        let all = [Holder::Actor, Holder::ModelTrainer, Holder::WeightMeta, Holder::Learner]
            .map(|h| ("p", footprint(&fine, 45, 17, h)));
        assert!(check(&all, &MACHINE).is_ok());
    }

    #[test]
    fn a_long_replay_is_allocated_in_full_but_touched_as_far_as_the_run_goes() {
        let c = config(Algo::Sac, &["replay.capacity=1000000", "run.steps=1000"]);
        let f = footprint(&c, 17, 6, Holder::SingleProcess);
        let replay = &f.parts[0];
        assert_eq!(replay.allocated / replay.touched, 1000);
        assert_eq!(bytes(3 << 30), "3.0 GiB");
    }
}
