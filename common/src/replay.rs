//! The replay buffer of real transitions: SAC's minibatches and, later, the model trainer's data.
//!
//! [`ReplayBuffer`] is a ring buffer of `f32` transitions stored as a structure of arrays: one
//! flat array per field, sample slot `s` of `obs` at `s * obs_dim..(s + 1) * obs_dim`. When full,
//! a push overwrites the oldest transition. Transitions are addressed by *logical* index:
//! `0` is the oldest stored, `len() - 1` the newest, and consecutive logical indices are
//! consecutive pushes (the ring never presents the newest next to the oldest).
//!
//! Everything is allocated by [`ReplayBuffer::new`]; [`push`](ReplayBuffer::push) never
//! allocates, and [`sample`](ReplayBuffer::sample) /
//! [`sample_subsequences`](ReplayBuffer::sample_subsequences) reuse the output buffers of a
//! [`Batch`] / [`SequenceBatch`] (they grow on first use only).
//!
//! # Memory
//!
//! Per transition: `obs` and `next_obs` (`4 · obs_dim` bytes each), `action` (`4 · act_dim`),
//! `reward` (4) and two flag bytes (`terminated`, episode end), so
//! [`bytes_per_transition`](ReplayBuffer::bytes_per_transition)`(o, a) = 4 · (2o + a + 1) + 2`
//! and [`memory_bytes`](ReplayBuffer::memory_bytes) `= capacity · bytes_per_transition` (the
//! heap arrays; the struct itself adds a few dozen bytes). At a capacity of 10⁶ (1 MB = 10⁶ B):
//!
//! | task | (obs, act) | bytes / transition | 10⁶ transitions |
//! |---|---|---|---|
//! | Swimmer | (8, 2) | 78 | 78 MB |
//! | Hopper | (11, 3) | 106 | 106 MB |
//! | HalfCheetah, Walker2d | (17, 6) | 166 | 166 MB |
//! | Ant | (27, 8) | 254 | 254 MB |
//! | SlimHumanoid | (45, 17) | 434 | 434 MB |
//!
//! # Episode ends
//!
//! Each slot keeps `terminated` and `episode_end = terminated || truncated`. SAC bootstraps
//! through truncation but not through termination, so a [`Batch`] carries `terminated` only;
//! episode ends delimit the contiguous runs [`sample_subsequences`](ReplayBuffer::sample_subsequences)
//! draws from. A transition pushed both terminated and truncated reads back from
//! [`get`](ReplayBuffer::get) as terminated and not truncated (termination takes precedence; the
//! two flags determine nothing else).
//!
//! # Checkpoints
//!
//! The buffer implements `serde::Serialize` / `Deserialize`; the round trip is exact (all values
//! are stored bit for bit). Only the `len` slots in use are written (a checkpoint at 10⁵ of 10⁶
//! transitions is a tenth of the arrays; they were written whole, 106 MB for Hopper, before).
//! Deserialisation checks the invariants (array lengths, ring position, flag values) and
//! rejects an inconsistent checkpoint with [`ReplayError::Corrupt`].

use std::borrow::Cow;

use rand::Rng;
use rand::RngExt;
use rand::seq::SliceRandom;

/// Rejection tries per subsequence start before [`ReplayBuffer::sample_subsequences`] switches
/// to exact enumeration of the valid starts for the rest of the batch.
const REJECTION_TRIES: usize = 64;

/// One transition `(s, a, r, s', terminated, truncated)`, borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// Observation `s` (`obs_dim` values).
    pub obs: &'a [f32],
    /// Action `a` (`act_dim` values).
    pub action: &'a [f32],
    /// Reward `r(s, a, s')`.
    pub reward: f32,
    /// Next observation `s'` (`obs_dim` values).
    pub next_obs: &'a [f32],
    /// `s'` is terminal: no bootstrapping from it.
    pub terminated: bool,
    /// The episode was cut at `s'` (time limit) without reaching a terminal state.
    pub truncated: bool,
}

/// Why a replay-buffer operation was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplayError {
    /// `capacity` is 0.
    #[error(
        "replay buffer capacity is 0; give a capacity of at least 1 transition (SAC uses 1_000_000)"
    )]
    ZeroCapacity,
    /// `obs_dim` or `act_dim` is 0.
    #[error(
        "replay buffer {name} is 0; pass the task's {name} (its TaskSpec), which is at least 1"
    )]
    ZeroDim {
        /// `"obs_dim"` or `"act_dim"`.
        name: &'static str,
    },
    /// The arrays would not fit in the address space.
    #[error(
        "replay buffer of {capacity} transitions with obs_dim {obs_dim}, act_dim {act_dim} \
         overflows usize; reduce the capacity"
    )]
    TooLarge {
        /// Requested observation size.
        obs_dim: usize,
        /// Requested action size.
        act_dim: usize,
        /// Requested capacity.
        capacity: usize,
    },
    /// A pushed slice has the wrong number of values.
    #[error("transition {field} has {got} values but the replay buffer stores {expected} ({dim})")]
    WrongLength {
        /// `"obs"`, `"action"` or `"next_obs"`.
        field: &'static str,
        /// Values given.
        got: usize,
        /// Values expected.
        expected: usize,
        /// `"obs_dim"` or `"act_dim"`.
        dim: &'static str,
    },
    /// Sampling from a buffer with no transitions.
    #[error("cannot sample from an empty replay buffer; push at least one transition first")]
    Empty,
    /// `h` is 0.
    #[error("subsequence length h is 0; h must be at least 1")]
    ZeroHorizon,
    /// No stored run of `h` consecutive transitions without an episode end before its last step.
    #[error(
        "no valid subsequence of length h = {h}: the longest stored run without an episode end \
         before its last step is {longest_run} transitions ({len} stored); use h <= {longest_run} \
         or wait for more data"
    )]
    NoValidStart {
        /// Requested length.
        h: usize,
        /// Longest stored run: consecutive transitions none of which but the last ends an episode.
        longest_run: usize,
        /// Transitions stored.
        len: usize,
    },
    /// A deserialised buffer violates an invariant.
    #[error("corrupt replay buffer checkpoint: {0}")]
    Corrupt(String),
}

/// A uniform minibatch of transitions, row-major: row `r` of `obs` at `r * obs_dim..`.
///
/// Filled by [`ReplayBuffer::sample`]; the vectors are resized to the batch and reused.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Rows sampled.
    pub n: usize,
    /// Observations, `n × obs_dim`.
    pub obs: Vec<f32>,
    /// Actions, `n × act_dim`.
    pub actions: Vec<f32>,
    /// Rewards, `n`.
    pub rewards: Vec<f32>,
    /// Next observations, `n × obs_dim`.
    pub next_obs: Vec<f32>,
    /// `1.0` where `next_obs` is terminal, else `0.0` (truncation is not termination), `n`.
    pub terminated: Vec<f32>,
    /// Logical index (0 = oldest) each row was drawn from, `n`.
    pub indices: Vec<usize>,
}

/// `n` contiguous length-`h` subsequences of real transitions.
///
/// Step `j` of sequence `k` is row `k * h + j`: its observation at `(k * h + j) * obs_dim..`,
/// its action at `(k * h + j) * act_dim..`, its reward at `k * h + j`. Filled by
/// [`ReplayBuffer::sample_subsequences`]; the vectors are resized and reused.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SequenceBatch {
    /// Steps per sequence.
    pub h: usize,
    /// Sequences sampled.
    pub n: usize,
    /// Observations, `n × h × obs_dim`.
    pub obs: Vec<f32>,
    /// Actions, `n × h × act_dim`.
    pub actions: Vec<f32>,
    /// Rewards, `n × h`.
    pub rewards: Vec<f32>,
    /// Next observations, `n × h × obs_dim`.
    pub next_obs: Vec<f32>,
    /// `1.0` where the step's `next_obs` is terminal, else `0.0`, `n × h` (only a last step can be).
    pub terminated: Vec<f32>,
    /// Logical index (0 = oldest) of each sequence's first step, `n`.
    pub starts: Vec<usize>,
}

impl SequenceBatch {
    /// Empties every vector (keeping their allocations) and sets `n = 0`.
    fn clear(&mut self, h: usize) {
        self.h = h;
        self.n = 0;
        self.obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.next_obs.clear();
        self.terminated.clear();
        self.starts.clear();
    }
}

/// Ring buffer of real transitions (structure of arrays). See the [module docs](self).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(try_from = "StoredReplayBuffer<'static>")]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    /// Transitions stored, `min(pushed, capacity)`.
    len: usize,
    /// Next slot written, `pushed % capacity`.
    head: usize,
    /// Transitions ever pushed.
    pushed: u64,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<u8>,
    episode_end: Vec<u8>,
}

/// What a checkpoint stores: the fields, with the arrays cut to the `len` slots in use.
/// Serialising borrows the buffer's arrays; deserialising owns them, and `TryFrom` checks them
/// before they become a [`ReplayBuffer`].
#[derive(serde::Serialize, serde::Deserialize)]
struct StoredReplayBuffer<'a> {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    head: usize,
    pushed: u64,
    obs: Cow<'a, [f32]>,
    actions: Cow<'a, [f32]>,
    rewards: Cow<'a, [f32]>,
    next_obs: Cow<'a, [f32]>,
    terminated: Cow<'a, [u8]>,
    episode_end: Cow<'a, [u8]>,
}

impl serde::Serialize for ReplayBuffer {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let (n, o, a) = (self.len, self.obs_dim, self.act_dim);
        StoredReplayBuffer {
            obs_dim: o,
            act_dim: a,
            capacity: self.capacity,
            len: n,
            head: self.head,
            pushed: self.pushed,
            obs: Cow::Borrowed(&self.obs[..n * o]),
            actions: Cow::Borrowed(&self.actions[..n * a]),
            rewards: Cow::Borrowed(&self.rewards[..n]),
            next_obs: Cow::Borrowed(&self.next_obs[..n * o]),
            terminated: Cow::Borrowed(&self.terminated[..n]),
            episode_end: Cow::Borrowed(&self.episode_end[..n]),
        }
        .serialize(serializer)
    }
}

/// A stored array grown with zeros to the `len` values of the buffer's full capacity.
fn padded<T: Clone + Default>(stored: Cow<'static, [T]>, len: usize) -> Vec<T> {
    let mut v = stored.into_owned();
    v.resize(len, T::default());
    v
}

impl TryFrom<StoredReplayBuffer<'static>> for ReplayBuffer {
    type Error = ReplayError;

    fn try_from(raw: StoredReplayBuffer<'static>) -> Result<Self, ReplayError> {
        let corrupt = |what: String| Err(ReplayError::Corrupt(what));
        // Same checks as `new` (dimensions, overflow).
        let (obs_len, act_len) =
            ReplayBuffer::dims_checked(raw.obs_dim, raw.act_dim, raw.capacity)?;
        let cap = raw.capacity;
        let expect_len = usize::try_from(raw.pushed.min(cap as u64)).unwrap_or(cap);
        let expect_head = usize::try_from(raw.pushed % cap as u64).unwrap_or(0);
        if raw.len != expect_len {
            return corrupt(format!(
                "len {} but {} pushed into capacity {cap} implies {expect_len}",
                raw.len, raw.pushed
            ));
        }
        if raw.head != expect_head {
            return corrupt(format!(
                "head {} but {} pushed into capacity {cap} implies {expect_head}",
                raw.head, raw.pushed
            ));
        }
        // The slots in use (what `serialize` writes), or every slot (older checkpoints).
        let n = raw.len;
        for (name, got, per) in [
            ("obs", raw.obs.len(), raw.obs_dim),
            ("actions", raw.actions.len(), raw.act_dim),
            ("rewards", raw.rewards.len(), 1),
            ("next_obs", raw.next_obs.len(), raw.obs_dim),
            ("terminated", raw.terminated.len(), 1),
            ("episode_end", raw.episode_end.len(), 1),
        ] {
            if got != n * per && got != cap * per {
                return corrupt(format!(
                    "{name} has {got} values, expected {} ({n} stored transitions) or {} (all {cap})",
                    n * per,
                    cap * per
                ));
            }
        }
        let (terminated, episode_end) = (padded(raw.terminated, cap), padded(raw.episode_end, cap));
        for (s, (&t, &e)) in terminated.iter().zip(&episode_end).enumerate() {
            if t > 1 || e > 1 || t > e {
                return corrupt(format!(
                    "slot {s}: terminated {t}, episode_end {e} (flags are 0/1 and terminated implies episode_end)"
                ));
            }
        }
        Ok(ReplayBuffer {
            obs_dim: raw.obs_dim,
            act_dim: raw.act_dim,
            capacity: raw.capacity,
            len: raw.len,
            head: raw.head,
            pushed: raw.pushed,
            obs: padded(raw.obs, obs_len),
            actions: padded(raw.actions, act_len),
            rewards: padded(raw.rewards, cap),
            next_obs: padded(raw.next_obs, obs_len),
            terminated,
            episode_end,
        })
    }
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions with all its arrays allocated.
    ///
    /// Errors if `capacity`, `obs_dim` or `act_dim` is 0, or the arrays overflow `usize`.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Result<Self, ReplayError> {
        let (obs_len, act_len) = Self::dims_checked(obs_dim, act_dim, capacity)?;
        Ok(ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            head: 0,
            pushed: 0,
            obs: vec![0.0; obs_len],
            actions: vec![0.0; act_len],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; obs_len],
            terminated: vec![0; capacity],
            episode_end: vec![0; capacity],
        })
    }

    /// Validates the shape; returns the lengths of the observation and action arrays.
    fn dims_checked(
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
    ) -> Result<(usize, usize), ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::ZeroCapacity);
        }
        if obs_dim == 0 {
            return Err(ReplayError::ZeroDim { name: "obs_dim" });
        }
        if act_dim == 0 {
            return Err(ReplayError::ZeroDim { name: "act_dim" });
        }
        let too_large = ReplayError::TooLarge { obs_dim, act_dim, capacity };
        let obs_len = obs_dim.checked_mul(capacity).ok_or(too_large.clone())?;
        let act_len = act_dim.checked_mul(capacity).ok_or(too_large.clone())?;
        Self::checked_bytes_per_transition(obs_dim, act_dim)
            .and_then(|b| b.checked_mul(capacity))
            .ok_or(too_large)?;
        Ok((obs_len, act_len))
    }

    fn checked_bytes_per_transition(obs_dim: usize, act_dim: usize) -> Option<usize> {
        let floats = obs_dim.checked_mul(2)?.checked_add(act_dim)?.checked_add(1)?;
        floats.checked_mul(size_of::<f32>())?.checked_add(2)
    }

    /// Heap bytes one stored transition takes: `4 · (2 · obs_dim + act_dim + 1) + 2`
    /// (saturating at `usize::MAX`).
    pub fn bytes_per_transition(obs_dim: usize, act_dim: usize) -> usize {
        Self::checked_bytes_per_transition(obs_dim, act_dim).unwrap_or(usize::MAX)
    }

    /// Heap bytes of the arrays, `capacity · bytes_per_transition(obs_dim, act_dim)`; all of it
    /// is allocated by [`new`](Self::new).
    pub fn memory_bytes(&self) -> usize {
        Self::bytes_per_transition(self.obs_dim, self.act_dim).saturating_mul(self.capacity)
    }

    /// Observation size.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action size.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Maximum number of transitions stored.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions stored, at most [`capacity`](Self::capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// No transition stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Transitions ever pushed, including overwritten ones.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Stores `t`, overwriting the oldest transition when full. Never allocates.
    ///
    /// Errors (storing nothing) if a slice's length is not `obs_dim` / `act_dim`.
    pub fn push(&mut self, t: Transition<'_>) -> Result<(), ReplayError> {
        for (field, got, expected, dim) in [
            ("obs", t.obs.len(), self.obs_dim, "obs_dim"),
            ("action", t.action.len(), self.act_dim, "act_dim"),
            ("next_obs", t.next_obs.len(), self.obs_dim, "obs_dim"),
        ] {
            if got != expected {
                return Err(ReplayError::WrongLength { field, got, expected, dim });
            }
        }
        let s = self.head;
        let (od, ad) = (self.obs_dim, self.act_dim);
        self.obs[s * od..(s + 1) * od].copy_from_slice(t.obs);
        self.actions[s * ad..(s + 1) * ad].copy_from_slice(t.action);
        self.next_obs[s * od..(s + 1) * od].copy_from_slice(t.next_obs);
        self.rewards[s] = t.reward;
        self.terminated[s] = u8::from(t.terminated);
        self.episode_end[s] = u8::from(t.terminated || t.truncated);
        self.head = if s + 1 == self.capacity { 0 } else { s + 1 };
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
        Ok(())
    }

    /// Physical slot of the oldest stored transition.
    fn oldest(&self) -> usize {
        // Before the ring wraps head == len and the oldest is slot 0; after, it is head.
        if self.len < self.capacity { 0 } else { self.head }
    }

    /// Physical slot of logical index `i < len`.
    fn slot(&self, i: usize) -> usize {
        let s = self.oldest() + i;
        if s >= self.capacity { s - self.capacity } else { s }
    }

    /// The transition at logical index `i` (0 = oldest stored, `len() - 1` = newest).
    ///
    /// `truncated` reads back as `episode_end && !terminated` (see the [module docs](self)).
    ///
    /// # Panics
    ///
    /// If `i >= len()`.
    pub fn get(&self, i: usize) -> Transition<'_> {
        assert!(i < self.len, "replay index {i} out of range: {} transitions stored", self.len);
        let s = self.slot(i);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let terminated = self.terminated[s] != 0;
        Transition {
            obs: &self.obs[s * od..(s + 1) * od],
            action: &self.actions[s * ad..(s + 1) * ad],
            reward: self.rewards[s],
            next_obs: &self.next_obs[s * od..(s + 1) * od],
            terminated,
            truncated: self.episode_end[s] != 0 && !terminated,
        }
    }

    /// Whether the transition at logical index `i` ends an episode.
    fn ends_episode(&self, i: usize) -> bool {
        self.episode_end[self.slot(i)] != 0
    }

    /// Draws `n` logical indices uniformly with replacement from `0..len()` and writes those
    /// transitions into `batch` (resizing its vectors; no allocation once they are large enough).
    ///
    /// Errors with [`ReplayError::Empty`] if nothing is stored (`batch` is then untouched).
    pub fn sample(
        &self,
        n: usize,
        rng: &mut dyn Rng,
        batch: &mut Batch,
    ) -> Result<(), ReplayError> {
        if self.is_empty() {
            return Err(ReplayError::Empty);
        }
        batch.indices.clear();
        batch.indices.extend((0..n).map(|_| rng.random_range(0..self.len)));
        let (od, ad) = (self.obs_dim, self.act_dim);
        batch.n = n;
        batch.obs.clear();
        batch.actions.clear();
        batch.rewards.clear();
        batch.next_obs.clear();
        batch.terminated.clear();
        for &i in &batch.indices {
            let s = self.slot(i);
            batch.obs.extend_from_slice(&self.obs[s * od..(s + 1) * od]);
            batch.actions.extend_from_slice(&self.actions[s * ad..(s + 1) * ad]);
            batch.rewards.push(self.rewards[s]);
            batch.next_obs.extend_from_slice(&self.next_obs[s * od..(s + 1) * od]);
            batch.terminated.push(f32::from(self.terminated[s]));
        }
        Ok(())
    }

    /// Calls `f(first, length)` for each maximal run of stored transitions none of which but the
    /// last ends an episode, in logical order. Runs end at an episode end or at the newest.
    fn for_each_run(&self, mut f: impl FnMut(usize, usize)) {
        let oldest = self.oldest();
        // Logical order is slots oldest..capacity then 0..oldest (the second part is empty
        // before the ring wraps, when oldest = 0).
        let (tail, wrapped) = if self.len < self.capacity {
            (&self.episode_end[..self.len], &self.episode_end[..0])
        } else {
            (&self.episode_end[oldest..], &self.episode_end[..oldest])
        };
        let mut run_start = 0;
        for (i, &e) in tail.iter().chain(wrapped).enumerate() {
            if e != 0 || i + 1 == self.len {
                f(run_start, i + 1 - run_start);
                run_start = i + 1;
            }
        }
    }

    /// Longest stored run (see [`ReplayError::NoValidStart`]).
    fn longest_run(&self) -> usize {
        let mut longest = 0;
        self.for_each_run(|_, l| longest = longest.max(l));
        longest
    }

    fn no_valid_start(&self, h: usize) -> ReplayError {
        ReplayError::NoValidStart { h, longest_run: self.longest_run(), len: self.len }
    }

    /// Whether logical `i` starts a valid length-`h` subsequence (`i + h <= len` is given).
    fn valid_start(&self, i: usize, h: usize) -> bool {
        (i..i + h - 1).all(|j| !self.ends_episode(j))
    }

    /// Draws `n` contiguous length-`h` subsequences of real transitions into `out`.
    ///
    /// A start at logical index `i` is valid iff `i + h - 1 < len()` and none of transitions
    /// `i..=i + h - 2` ends an episode (the last step may). Starts are drawn uniformly among
    /// all valid starts, with replacement: rejection sampling over `0..=len - h`, switching to
    /// an exact enumeration of the valid starts for the rest of the batch if a draw is rejected
    /// 64 times in a row (either way each start is exactly uniform; the enumeration costs one
    /// pass over the episode-end flags plus sorting the remaining draws in place).
    ///
    /// Errors with [`ReplayError::ZeroHorizon`] if `h == 0`, [`ReplayError::Empty`] if nothing
    /// is stored, and [`ReplayError::NoValidStart`] if no start is valid; on error `out` is
    /// either untouched or emptied (`n = 0`, all vectors empty).
    pub fn sample_subsequences(
        &self,
        h: usize,
        n: usize,
        rng: &mut dyn Rng,
        out: &mut SequenceBatch,
    ) -> Result<(), ReplayError> {
        if h == 0 {
            return Err(ReplayError::ZeroHorizon);
        }
        if self.is_empty() {
            return Err(ReplayError::Empty);
        }
        if h > self.len {
            return Err(self.no_valid_start(h));
        }
        let candidates = self.len - h + 1;
        out.starts.clear();
        // Rejection sampling: a uniform candidate, kept if valid, is uniform over valid starts.
        'draws: while out.starts.len() < n {
            for _ in 0..REJECTION_TRIES {
                let i = rng.random_range(0..candidates);
                if self.valid_start(i, h) {
                    out.starts.push(i);
                    continue 'draws;
                }
            }
            break;
        }
        let k0 = out.starts.len();
        if k0 < n {
            // Exact fallback: rank valid starts in logical order (a run of length l >= h has
            // l - h + 1 of them, its first ones), draw ranks, map them in one sorted pass, then
            // shuffle so the draws stay exchangeable (i.i.d.) in batch order.
            let mut valid = 0usize;
            self.for_each_run(|_, l| valid += (l + 1).saturating_sub(h));
            if valid == 0 {
                out.clear(h);
                return Err(self.no_valid_start(h));
            }
            out.starts.extend((k0..n).map(|_| rng.random_range(0..valid)));
            let ranks = &mut out.starts[k0..];
            ranks.sort_unstable();
            let (mut next, mut before) = (0usize, 0usize);
            self.for_each_run(|first, l| {
                let m = (l + 1).saturating_sub(h);
                while next < ranks.len() && ranks[next] < before + m {
                    ranks[next] = first + (ranks[next] - before);
                    next += 1;
                }
                before += m;
            });
            debug_assert_eq!(next, ranks.len());
            ranks.shuffle(rng);
        }

        let (od, ad) = (self.obs_dim, self.act_dim);
        out.h = h;
        out.n = n;
        out.obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.next_obs.clear();
        out.terminated.clear();
        for &start in &out.starts {
            for i in start..start + h {
                let s = self.slot(i);
                out.obs.extend_from_slice(&self.obs[s * od..(s + 1) * od]);
                out.actions.extend_from_slice(&self.actions[s * ad..(s + 1) * ad]);
                out.rewards.push(self.rewards[s]);
                out.next_obs.extend_from_slice(&self.next_obs[s * od..(s + 1) * od]);
                out.terminated.push(f32::from(self.terminated[s]));
            }
        }
        Ok(())
    }
}
