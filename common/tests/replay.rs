//! The replay buffer: ring order, uniform minibatches, episode-respecting subsequences, errors,
//! checkpoints, and no allocation in steady state.
//!
//! Transitions encode their push index `k` in every field (see [`fields`]), so a sampled row can
//! be checked field by field against the push it must have come from.

use std::collections::{BTreeMap, BTreeSet};

mod counting_alloc;

use counting_alloc::allocations_during;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::replay::*;

const OBS: usize = 2;
const ACT: usize = 3;

/// The fields of push `k`: obs `[k, k+0.5]`, action `[-k, k+0.25, 7]`, reward `10k + 1`,
/// next_obs `[k+0.75, -k-0.5]`.
fn fields(k: usize) -> ([f32; OBS], [f32; ACT], f32, [f32; OBS]) {
    let x = k as f32;
    ([x, x + 0.5], [-x, x + 0.25, 7.0], 10.0 * x + 1.0, [x + 0.75, -x - 0.5])
}

/// Pushes transition `k` with the given flags.
fn push_k(buf: &mut ReplayBuffer, k: usize, terminated: bool, truncated: bool) {
    let (o, a, r, n) = fields(k);
    buf.push(Transition { obs: &o, action: &a, reward: r, next_obs: &n, terminated, truncated })
        .unwrap();
}

/// Flags of push `k` in the simple tests: terminated every 3rd, truncated every 5th otherwise.
fn flags(k: usize) -> (bool, bool) {
    (k.is_multiple_of(3), k.is_multiple_of(5) && !k.is_multiple_of(3))
}

fn filled(capacity: usize, pushes: usize) -> ReplayBuffer {
    let mut buf = ReplayBuffer::new(OBS, ACT, capacity).unwrap();
    for k in 0..pushes {
        let (t, u) = flags(k);
        push_k(&mut buf, k, t, u);
    }
    buf
}

/// Asserts a stored transition is push `k` with the flags `flags(k)`.
fn assert_is(t: Transition<'_>, k: usize) {
    let (o, a, r, n) = fields(k);
    let (term, trunc) = flags(k);
    assert_eq!((t.obs, t.action, t.reward, t.next_obs), (&o[..], &a[..], r, &n[..]), "push {k}");
    assert_eq!((t.terminated, t.truncated), (term, trunc), "flags of push {k}");
}

/// The push index a stored observation encodes.
fn decode(obs: &[f32]) -> usize {
    let k = obs[0] as usize;
    assert_eq!(obs, fields(k).0, "not an observation that was pushed");
    k
}

/// Checks every row of `batch` is one pushed transition, the one its index names.
fn assert_batch_consistent(buf: &ReplayBuffer, batch: &Batch, n: usize) {
    assert_eq!(batch.n, n);
    assert_eq!(
        (
            batch.obs.len(),
            batch.actions.len(),
            batch.rewards.len(),
            batch.next_obs.len(),
            batch.terminated.len(),
            batch.indices.len()
        ),
        (n * OBS, n * ACT, n, n * OBS, n, n)
    );
    let oldest = buf.pushed() as usize - buf.len();
    for r in 0..n {
        let k = decode(&batch.obs[r * OBS..(r + 1) * OBS]);
        let (_, a, rew, next) = fields(k);
        assert!((oldest..buf.pushed() as usize).contains(&k), "push {k} is not stored");
        assert_eq!(k, oldest + batch.indices[r], "row {r}: index and data disagree");
        assert_eq!(&batch.actions[r * ACT..(r + 1) * ACT], a, "row {r}");
        assert_eq!(batch.rewards[r], rew, "row {r}");
        assert_eq!(&batch.next_obs[r * OBS..(r + 1) * OBS], next, "row {r}");
        let term = if flags(k).0 { 1.0 } else { 0.0 };
        assert_eq!(batch.terminated[r], term, "row {r}: terminated (not truncated) of push {k}");
    }
}

#[test]
fn push_and_get_keep_order_and_overwrite_the_oldest_after_wrapping() {
    let mut buf = ReplayBuffer::new(OBS, ACT, 5).unwrap();
    assert!(buf.is_empty());
    assert_eq!((buf.obs_dim(), buf.act_dim(), buf.capacity()), (OBS, ACT, 5));
    for k in 0..3 {
        let (t, u) = flags(k);
        push_k(&mut buf, k, t, u);
    }
    assert_eq!((buf.len(), buf.pushed(), buf.is_empty()), (3, 3, false));
    for i in 0..3 {
        assert_is(buf.get(i), i);
    }
    // Fill exactly, then wrap twice over.
    for k in 3..12 {
        let (t, u) = flags(k);
        push_k(&mut buf, k, t, u);
        assert_eq!(buf.len(), (k + 1).min(5));
        assert_is(buf.get(buf.len() - 1), k); // newest
        assert_is(buf.get(0), (k + 1).saturating_sub(5)); // oldest surviving
    }
    assert_eq!((buf.len(), buf.pushed()), (5, 12));
    for i in 0..5 {
        assert_is(buf.get(i), 7 + i);
    }
}

#[test]
fn terminated_and_truncated_read_back() {
    let mut buf = ReplayBuffer::new(OBS, ACT, 4).unwrap();
    push_k(&mut buf, 0, false, false);
    push_k(&mut buf, 1, true, false);
    push_k(&mut buf, 2, false, true);
    push_k(&mut buf, 3, true, true);
    let got: Vec<_> = (0..4).map(|i| (buf.get(i).terminated, buf.get(i).truncated)).collect();
    // Both flags at once reads back as terminated (documented: termination takes precedence).
    assert_eq!(got, [(false, false), (true, false), (false, true), (true, false)]);
}

#[test]
#[should_panic(expected = "replay index 3 out of range: 3 transitions stored")]
fn get_past_the_end_panics() {
    filled(5, 3).get(3);
}

#[test]
fn sample_returns_only_stored_transitions_with_consistent_fields() {
    let buf = filled(50, 123); // wrapped: pushes 73..123 stored
    let mut rng = StdRng::seed_from_u64(3);
    let mut batch = Batch::default();
    buf.sample(1000, &mut rng, &mut batch).unwrap();
    assert_batch_consistent(&buf, &batch, 1000);
    // Reused with a smaller batch: shrinks to it.
    buf.sample(7, &mut rng, &mut batch).unwrap();
    assert_batch_consistent(&buf, &batch, 7);
    // Not yet wrapped.
    let young = filled(50, 20);
    young.sample(300, &mut rng, &mut batch).unwrap();
    assert_batch_consistent(&young, &batch, 300);
    assert!(batch.indices.iter().all(|&i| i < 20));
}

#[test]
fn sample_is_reproducible_with_a_seed_and_differs_with_another() {
    let buf = filled(64, 200);
    let draw = |seed| {
        let mut batch = Batch::default();
        buf.sample(128, &mut StdRng::seed_from_u64(seed), &mut batch).unwrap();
        batch
    };
    assert_eq!(draw(11), draw(11));
    assert_ne!(draw(11).indices, draw(12).indices);
}

#[test]
fn sample_is_roughly_uniform() {
    let buf = filled(10, 25); // wrapped
    let mut rng = StdRng::seed_from_u64(5);
    let mut batch = Batch::default();
    let mut counts = [0usize; 10];
    for _ in 0..20 {
        buf.sample(1000, &mut rng, &mut batch).unwrap();
        for &i in &batch.indices {
            counts[i] += 1;
        }
    }
    assert_eq!(counts.iter().sum::<usize>(), 20_000);
    for (i, &c) in counts.iter().enumerate() {
        assert!((1600..=2400).contains(&c), "slot {i} drawn {c} times of 20 000, expected ~2000");
    }
}

/// A wrapped ring of short random episodes; returns the buffer and each push's episode-end flag.
fn random_episodes(capacity: usize, pushes: usize, max_len: usize, seed: u64) -> ReplayBuffer {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut buf = ReplayBuffer::new(OBS, ACT, capacity).unwrap();
    let mut left = rng.random_range(1..=max_len);
    for k in 0..pushes {
        left -= 1;
        let end = left == 0;
        let terminated = end && rng.random::<bool>();
        push_k(&mut buf, k, terminated, end && !terminated);
        if end {
            left = rng.random_range(1..=max_len);
        }
    }
    buf
}

fn ends(buf: &ReplayBuffer, i: usize) -> bool {
    let t = buf.get(i);
    t.terminated || t.truncated
}

/// Valid starts by brute force, straight from the definition.
fn brute_force_starts(buf: &ReplayBuffer, h: usize) -> BTreeSet<usize> {
    (0..buf.len())
        .filter(|&i| i + h - 1 < buf.len() && (i..i + h - 1).all(|j| !ends(buf, j)))
        .collect()
}

/// Checks every sequence of `out` is real, contiguous, within one episode, and laid out right;
/// returns how often each start was drawn.
fn check_sequences(buf: &ReplayBuffer, out: &SequenceBatch, h: usize, n: usize) -> Vec<usize> {
    assert_eq!((out.h, out.n), (h, n));
    assert_eq!(
        (
            out.obs.len(),
            out.actions.len(),
            out.rewards.len(),
            out.next_obs.len(),
            out.terminated.len(),
            out.starts.len()
        ),
        (n * h * OBS, n * h * ACT, n * h, n * h * OBS, n * h, n)
    );
    let oldest = buf.pushed() as usize - buf.len();
    for (k, &start) in out.starts.iter().enumerate() {
        assert!(start + h - 1 < buf.len(), "sequence {k} runs past the newest");
        let first = decode(&out.obs[k * h * OBS..(k * h + 1) * OBS]);
        assert_eq!(first, oldest + start, "sequence {k}: start index and data disagree");
        for j in 0..h {
            let row = k * h + j;
            let pushed = decode(&out.obs[row * OBS..(row + 1) * OBS]);
            assert_eq!(pushed, first + j, "sequence {k} step {j}: not consecutive pushes");
            let (_, a, r, next) = fields(pushed);
            assert_eq!(&out.actions[row * ACT..(row + 1) * ACT], a);
            assert_eq!(out.rewards[row], r);
            assert_eq!(&out.next_obs[row * OBS..(row + 1) * OBS], next);
            let t = buf.get(start + j);
            assert_eq!(out.terminated[row], if t.terminated { 1.0 } else { 0.0 });
            if j + 1 < h {
                assert!(
                    !(t.terminated || t.truncated),
                    "sequence {k} (start {start}) crosses an episode end at step {j}"
                );
            }
        }
    }
    let mut counts = vec![0; buf.len()];
    for &s in &out.starts {
        counts[s] += 1;
    }
    counts
}

#[test]
fn subsequences_stay_within_episodes_and_cover_every_valid_start() {
    for (seed, capacity, pushes, max_len, h) in [
        (1, 60, 251, 6, 3),
        (2, 60, 251, 6, 1),
        (3, 37, 100, 4, 4),
        (4, 200, 150, 9, 5), // not wrapped
    ] {
        let buf = random_episodes(capacity, pushes, max_len, seed);
        let valid = brute_force_starts(&buf, h);
        assert!(!valid.is_empty());
        if h > 1 {
            assert!(valid.len() < buf.len() + 1 - h, "seed {seed}: every start valid");
        }
        let mut rng = StdRng::seed_from_u64(seed + 100);
        let mut out = SequenceBatch::default();
        let mut drawn = BTreeSet::new();
        for _ in 0..40 {
            buf.sample_subsequences(h, 500, &mut rng, &mut out).unwrap();
            check_sequences(&buf, &out, h, 500);
            drawn.extend(out.starts.iter().copied());
        }
        assert_eq!(drawn, valid, "seed {seed}: drawn starts differ from the valid ones");
    }
}

#[test]
fn subsequence_starts_are_uniform_over_valid_starts_even_when_rare() {
    // 1300 pushes into 1000 slots (pushes 300..1300 stored, logical = push − 300). Every push
    // ends an episode except inside these runs (push ranges; the last one is the newest push and
    // ends nothing): the valid starts for h = 4 are few (11 of 997 candidates), so rejection
    // sampling often gives up and the exact enumeration is exercised too.
    let runs = [(298, 303), (500, 505), (995, 1003), (1296, 1299)];
    let in_run = |k: usize| runs.iter().any(|&(a, b)| (a..b).contains(&k));
    let mut buf = ReplayBuffer::new(OBS, ACT, 1000).unwrap();
    for k in 0..1300 {
        let end = !in_run(k) && k != 1299;
        push_k(&mut buf, k, end && k.is_multiple_of(2), end && k % 2 == 1);
    }
    let h = 4;
    // Oldest partial episode (push 300 = logical 0), a run of 6, a run of 9 across the physical
    // wrap (slots 995..999, 0..3), and the newest, unfinished run of 4.
    let expected: BTreeSet<usize> = [300]
        .into_iter()
        .chain(500..=502)
        .chain(995..=1000)
        .chain([1296])
        .map(|k| k - 300)
        .collect();
    assert_eq!(brute_force_starts(&buf, h), expected);

    let mut rng = StdRng::seed_from_u64(9);
    let mut out = SequenceBatch::default();
    let mut counts = BTreeMap::new();
    for _ in 0..22 {
        buf.sample_subsequences(h, 1000, &mut rng, &mut out).unwrap();
        for (s, c) in check_sequences(&buf, &out, h, 1000).into_iter().enumerate() {
            if c > 0 {
                *counts.entry(s).or_insert(0) += c;
            }
        }
    }
    assert_eq!(counts.keys().copied().collect::<BTreeSet<_>>(), expected);
    for (s, c) in counts {
        assert!((1600..=2400).contains(&c), "start {s} drawn {c} times of 22 000, expected ~2000");
    }

    // A single valid start among thousands of candidates: always drawn, and it terminates.
    let mut one = ReplayBuffer::new(OBS, ACT, 5000).unwrap();
    for k in 0..5000 {
        push_k(&mut one, k, false, !(2000..2009).contains(&k));
    }
    one.sample_subsequences(10, 300, &mut rng, &mut out).unwrap();
    check_sequences(&one, &out, 10, 300);
    assert!(out.starts.iter().all(|&s| s == 2000));
}

#[test]
fn subsequences_are_reproducible_with_a_seed() {
    let buf = random_episodes(80, 300, 5, 7);
    let draw = |seed| {
        let mut out = SequenceBatch::default();
        buf.sample_subsequences(3, 64, &mut StdRng::seed_from_u64(seed), &mut out).unwrap();
        out
    };
    assert_eq!(draw(1), draw(1));
    assert_ne!(draw(1).starts, draw(2).starts);
}

#[test]
fn subsequence_errors() {
    let mut rng = StdRng::seed_from_u64(0);
    let mut out = SequenceBatch::default();
    // Episodes of length 2: no run of 3.
    let mut buf = ReplayBuffer::new(OBS, ACT, 10).unwrap();
    for k in 0..25 {
        push_k(&mut buf, k, false, k % 2 == 1);
    }
    let err = buf.sample_subsequences(3, 8, &mut rng, &mut out).unwrap_err();
    assert_eq!(err, ReplayError::NoValidStart { h: 3, longest_run: 2, len: 10 });
    let msg = err.to_string();
    assert!(
        msg.contains("h = 3") && msg.contains("longest stored run") && msg.contains(" 2 "),
        "{msg}"
    );
    assert_eq!(out.n, 0);
    assert!(out.obs.is_empty() && out.starts.is_empty());
    // h = 2 works there.
    buf.sample_subsequences(2, 8, &mut rng, &mut out).unwrap();
    check_sequences(&buf, &out, 2, 8);
    // Longer than the whole buffer.
    assert_eq!(
        buf.sample_subsequences(11, 1, &mut rng, &mut out),
        Err(ReplayError::NoValidStart { h: 11, longest_run: 2, len: 10 })
    );
    assert_eq!(buf.sample_subsequences(0, 1, &mut rng, &mut out), Err(ReplayError::ZeroHorizon));
    let empty = ReplayBuffer::new(OBS, ACT, 10).unwrap();
    assert_eq!(empty.sample_subsequences(1, 1, &mut rng, &mut out), Err(ReplayError::Empty));
}

#[test]
fn errors_name_the_problem() {
    let mut rng = StdRng::seed_from_u64(0);
    let mut buf = ReplayBuffer::new(OBS, ACT, 4).unwrap();
    let mut batch = Batch::default();
    assert_eq!(buf.sample(1, &mut rng, &mut batch), Err(ReplayError::Empty));
    assert!(ReplayError::Empty.to_string().contains("empty replay buffer"));

    let (o, a, r, n) = fields(0);
    let bad = [
        (
            Transition {
                obs: &o[..1],
                action: &a,
                reward: r,
                next_obs: &n,
                terminated: false,
                truncated: false,
            },
            "obs",
            1,
            2,
        ),
        (
            Transition {
                obs: &o,
                action: &[1.0; 4],
                reward: r,
                next_obs: &n,
                terminated: false,
                truncated: false,
            },
            "action",
            4,
            3,
        ),
        (
            Transition {
                obs: &o,
                action: &a,
                reward: r,
                next_obs: &[],
                terminated: false,
                truncated: false,
            },
            "next_obs",
            0,
            2,
        ),
    ];
    for (t, field, got, expected) in bad {
        let err = buf.push(t).unwrap_err();
        assert!(
            matches!(err, ReplayError::WrongLength { field: f, got: g, expected: e, .. } if (f, g, e) == (field, got, expected)),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(msg.contains(field) && msg.contains(&format!("{got} values")), "{msg}");
    }
    assert_eq!((buf.len(), buf.pushed()), (0, 0), "a rejected push stored something");

    assert_eq!(ReplayBuffer::new(OBS, ACT, 0), Err(ReplayError::ZeroCapacity));
    assert!(ReplayError::ZeroCapacity.to_string().contains("capacity is 0"));
    assert_eq!(ReplayBuffer::new(0, ACT, 4), Err(ReplayError::ZeroDim { name: "obs_dim" }));
    assert_eq!(ReplayBuffer::new(OBS, 0, 4), Err(ReplayError::ZeroDim { name: "act_dim" }));
    assert!(ReplayBuffer::new(0, ACT, 4).unwrap_err().to_string().contains("obs_dim is 0"));
    assert!(matches!(ReplayBuffer::new(usize::MAX / 2, 1, 4), Err(ReplayError::TooLarge { .. })));
}

#[test]
fn memory_matches_the_documented_table() {
    // (obs, act) → bytes per transition, as in the module docs.
    for ((o, a), bytes) in
        [((8, 2), 78), ((11, 3), 106), ((17, 6), 166), ((27, 8), 254), ((45, 17), 434)]
    {
        assert_eq!(ReplayBuffer::bytes_per_transition(o, a), bytes, "({o}, {a})");
    }
    let buf = ReplayBuffer::new(11, 3, 1000).unwrap();
    assert_eq!(buf.memory_bytes(), 106_000);
}

#[test]
fn serde_round_trip_is_exact() {
    let mut rng = StdRng::seed_from_u64(21);
    let mut buf = ReplayBuffer::new(3, 2, 16).unwrap();
    let special = [-0.0f32, f32::MIN_POSITIVE / 3.0, f32::MAX, 1.0e-30, std::f32::consts::PI];
    for k in 0..41 {
        let mut obs = [0.0f32; 3];
        obs.iter_mut().for_each(|x| *x = rng.random_range(-10.0..10.0));
        obs[0] = special[k % special.len()];
        let next: [f32; 3] = [rng.random(), rng.random(), -rng.random::<f32>()];
        let act: [f32; 2] = [rng.random_range(-1.0..1.0), special[(k + 1) % special.len()]];
        let t = Transition {
            obs: &obs,
            action: &act,
            reward: rng.random_range(-5.0..5.0),
            next_obs: &next,
            terminated: k.is_multiple_of(7),
            truncated: k.is_multiple_of(4),
        };
        buf.push(t).unwrap();
    }
    let json = serde_json::to_string(&buf).unwrap();
    let back: ReplayBuffer = serde_json::from_str(&json).unwrap();
    assert_eq!(back, buf);
    // Bit for bit (PartialEq treats −0.0 = 0.0).
    for i in 0..buf.len() {
        let (x, y) = (buf.get(i), back.get(i));
        let bits = |t: Transition<'_>| {
            let mut v: Vec<u32> =
                t.obs.iter().chain(t.action).chain(t.next_obs).map(|f| f.to_bits()).collect();
            v.push(t.reward.to_bits());
            v
        };
        assert_eq!(bits(x), bits(y), "transition {i}");
    }
    // The restored buffer behaves identically: same draws, same ring position.
    let (mut b1, mut b2) = (Batch::default(), Batch::default());
    buf.sample(50, &mut StdRng::seed_from_u64(1), &mut b1).unwrap();
    back.sample(50, &mut StdRng::seed_from_u64(1), &mut b2).unwrap();
    assert_eq!(b1, b2);
    let (mut a, mut b) = (buf.clone(), back);
    let t = Transition {
        obs: &[1.0, 2.0, 3.0],
        action: &[4.0, 5.0],
        reward: 6.0,
        next_obs: &[7.0, 8.0, 9.0],
        terminated: false,
        truncated: true,
    };
    a.push(t).unwrap();
    b.push(t).unwrap();
    assert_eq!(a, b);
    assert_eq!((b.len(), b.pushed(), b.get(15)), (16, 42, t));
}

#[test]
fn a_partly_filled_buffer_stores_only_its_transitions() {
    let buf = filled(1000, 30);
    let stored: serde_json::Value = serde_json::to_value(&buf).unwrap();
    assert_eq!(stored["obs"].as_array().map(Vec::len), Some(30 * OBS));
    assert_eq!(stored["rewards"].as_array().map(Vec::len), Some(30));
    let back: ReplayBuffer = serde_json::from_value(stored.clone()).unwrap();
    assert_eq!(back, buf);
    // It fills on as the original does, past the stored slots and around the ring.
    let (mut a, mut b) = (buf, back);
    for k in 30..1100 {
        let (term, trunc) = flags(k);
        push_k(&mut a, k, term, trunc);
        push_k(&mut b, k, term, trunc);
    }
    assert_eq!(a, b);
    // Checkpoints that stored every slot (before the arrays were cut) still load.
    let mut whole = stored;
    for (field, per) in [("obs", OBS), ("actions", ACT), ("next_obs", OBS)] {
        let mut v = whole[field].as_array().cloned().unwrap_or_default();
        v.resize(1000 * per, 0.0.into());
        whole[field] = v.into();
    }
    for field in ["rewards", "terminated", "episode_end"] {
        let zero = if field == "rewards" { 0.0.into() } else { 0.into() };
        let mut v = whole[field].as_array().cloned().unwrap_or_default();
        v.resize(1000, zero);
        whole[field] = v.into();
    }
    assert_eq!(serde_json::from_value::<ReplayBuffer>(whole).unwrap(), filled(1000, 30));
}

#[test]
fn corrupt_checkpoints_are_rejected() {
    let buf = filled(8, 11);
    let good: serde_json::Value = serde_json::to_value(&buf).unwrap();
    let tamper = |field: &str, value: serde_json::Value| {
        let mut v = good.clone();
        v[field] = value;
        serde_json::from_value::<ReplayBuffer>(v).unwrap_err().to_string()
    };
    assert!(tamper("head", 0.into()).contains("head 0"), "{}", tamper("head", 0.into()));
    assert!(tamper("len", 5.into()).contains("len 5"));
    let msg = tamper("rewards", serde_json::json!([1.0, 2.0]));
    assert!(msg.contains("rewards has 2 values, expected 8"), "{msg}");
    assert!(tamper("capacity", 0.into()).contains("capacity is 0"));
    let mut flags = good["terminated"].clone();
    flags[0] = 1.into(); // slot 0 holds push 8, which ends no episode
    let msg = tamper("terminated", flags);
    assert!(msg.contains("slot 0") && msg.contains("terminated implies episode_end"), "{msg}");
    assert_eq!(serde_json::from_value::<ReplayBuffer>(good).unwrap(), buf);
}

#[test]
fn push_and_sampling_allocate_nothing_in_steady_state() {
    let mut buf = random_episodes(300, 1000, 6, 13);
    let mut rng = StdRng::seed_from_u64(4);
    let (mut batch, mut seq) = (Batch::default(), SequenceBatch::default());
    let mut k = 1000;
    let n = allocations_during(&mut || {
        for _ in 0..50 {
            push_k(&mut buf, k, false, k.is_multiple_of(4));
            k += 1;
        }
        buf.sample(256, &mut rng, &mut batch).unwrap();
        buf.sample_subsequences(3, 64, &mut rng, &mut seq).unwrap();
    });
    assert_eq!(n, 0, "push / sample / sample_subsequences allocated {n} times");

    // The exact-enumeration path too: valid starts are rare (h = 8, episodes of 1 but one run).
    let mut rare = ReplayBuffer::new(OBS, ACT, 2000).unwrap();
    for k in 0..2500 {
        push_k(&mut rare, k, !(1000..1010).contains(&k), false);
    }
    let n = allocations_during(&mut || {
        rare.sample_subsequences(8, 64, &mut rng, &mut seq).unwrap();
    });
    assert_eq!(n, 0, "exact subsequence sampling allocated {n} times");
    assert!(seq.starts.iter().all(|&s| (500..=503).contains(&s)));
    // Batch order carries no information (draws are i.i.d.): the enumeration's sorted draws are
    // shuffled back. Four equally likely starts: a random order has ~24 descents in 64.
    let descents = seq.starts.windows(2).filter(|w| w[0] > w[1]).count();
    assert!(descents > 8, "only {descents} descents: {:?}", seq.starts);
}
