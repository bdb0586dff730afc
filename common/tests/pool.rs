//! The imaginary pool: retention by iteration, and sampled transitions that are real samples
//! of their sets, carrying their sets' weights.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::pool::ImaginaryPool;
use rewsac_common::replay::Batch;

const OBS: usize = 2;
const ACT: usize = 1;
const K: usize = 3;

/// `sets` sets of generation `g`, every value encoding (g, set, sample).
fn generation(g: usize, sets: usize) -> TransitionSets {
    let mut t = TransitionSets { obs_dim: OBS, act_dim: ACT, samples: K, ..Default::default() };
    for s in 0..sets {
        let id = (g * 1000 + s * 10) as f32;
        t.states.extend([id, id + 0.5]);
        t.actions.push(-id);
        for k in 0..K {
            t.rewards.push(id + k as f32);
            t.next_states.extend([id + k as f32, id + k as f32 + 0.25]);
            t.terminals.push(f32::from(u8::from(k == 2)));
        }
        t.rollout.push(s as u32);
        t.depth.push(0);
        t.features.extend([0.0; 2 * OBS + ACT + 1]);
    }
    t
}

#[test]
fn the_pool_keeps_the_last_iterations() {
    let mut pool = ImaginaryPool::new(3);
    assert!(pool.is_empty());
    for g in 0..5 {
        let dropped = pool.push(generation(g, g + 1));
        // The first three fill the pool; then each push hands back the oldest iteration.
        let expected = (g >= 3).then(|| generation(g - 3, g - 2));
        assert_eq!(dropped, expected, "push {g}");
    }
    // Generations 2, 3, 4 remain: 3 + 4 + 5 sets of K samples.
    assert_eq!(pool.len(), (3 + 4 + 5) * K);
    let mut batch = Batch::default();
    let mut w = Vec::new();
    pool.sample(500, &mut StdRng::seed_from_u64(1), &mut batch, &mut w);
    assert!(batch.obs.chunks_exact(OBS).all(|o| o[0] >= 2000.0), "nothing of dropped iterations");
}

#[test]
fn samples_are_transitions_of_their_sets_with_their_weights() {
    let mut pool = ImaginaryPool::new(10);
    pool.push_weighted(generation(1, 4), vec![0.1, 0.2, 0.3, 0.4]);
    pool.push_weighted(generation(2, 2), vec![0.5, 0.6]);
    let (mut batch, mut w) = (Batch::default(), Vec::new());
    pool.sample(2000, &mut StdRng::seed_from_u64(2), &mut batch, &mut w);
    assert_eq!((batch.n, w.len(), batch.rewards.len()), (2000, 2000, 2000));
    let mut per_generation = [0usize; 3];
    #[allow(clippy::needless_range_loop)] // r indexes five parallel arrays
    for r in 0..batch.n {
        let id = batch.obs[r * OBS];
        let (g, set) = ((id / 1000.0) as usize, ((id % 1000.0) / 10.0) as usize);
        assert_eq!(batch.obs[r * OBS + 1], id + 0.5);
        assert_eq!(batch.actions[r], -id);
        let k = (batch.rewards[r] - id) as usize;
        assert!(k < K);
        assert_eq!(&batch.next_obs[r * OBS..(r + 1) * OBS], &[id + k as f32, id + k as f32 + 0.25]);
        assert_eq!(batch.terminated[r], f32::from(u8::from(k == 2)));
        let expected = if g == 1 { [0.1, 0.2, 0.3, 0.4][set] } else { [0.5, 0.6][set] };
        assert_eq!(w[r], expected, "the weight of set {set} of iteration {g}");
        per_generation[g] += 1;
    }
    // Uniform over transitions: iteration 1 holds 4 of the 6 sets.
    let share = per_generation[1] as f64 / 2000.0;
    assert!((share - 4.0 / 6.0).abs() < 0.05, "{share}");
    let (mut again, mut w2) = (Batch::default(), Vec::new());
    pool.sample(2000, &mut StdRng::seed_from_u64(2), &mut again, &mut w2);
    assert_eq!((batch, w), (again, w2), "the same seed draws the same transitions");
}

/// Generation `g` as rollouts of depth 3, 1 and 2 in the imaginer's depth-major order, with
/// distinct feature rows.
fn rollouts(g: usize, rng: &mut StdRng) -> TransitionSets {
    use rand::RngExt;
    let mut t = generation(g, 6);
    t.rollout = vec![0, 1, 2, 0, 2, 0];
    t.depth = vec![0, 0, 0, 1, 1, 2];
    let dim = 2 * OBS + ACT + 1;
    t.features = (0..6 * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    t
}

/// Lazily rescored draws carry exactly the weights the newest weight network gives their
/// whole iteration, before and after the network changes; the draws are `sample`'s.
#[test]
fn scored_draws_carry_the_newest_weights() {
    use rewsac_common::algo::pool::SetScorer;
    use rewsac_common::algo::reweight::Reweighter;
    use rewsac_common::config::{Overrides, Preset, resolve};

    let mut rng = StdRng::seed_from_u64(8);
    let config = resolve(Preset::Smoke, &Overrides::default()).map_err(|e| e.to_string());
    let config = config.unwrap_or_else(|e| panic!("{e}"));
    let mut reweighter = Reweighter::new(OBS, ACT, &config.reweight, &mut rng);
    let generations: Vec<TransitionSets> = (0..3).map(|g| rollouts(g, &mut rng)).collect();
    let (mut pool, mut plain) = (ImaginaryPool::new(5), ImaginaryPool::new(5));
    for g in &generations {
        pool.push(g.clone());
        plain.push(g.clone());
        reweighter.observe(g);
    }
    for round in 0..2 {
        let (mut batch, mut w, mut plain_batch, mut ones) =
            (Batch::default(), Vec::new(), Batch::default(), Vec::new());
        pool.sample_scored(
            200,
            &mut StdRng::seed_from_u64(round),
            &mut reweighter,
            &mut batch,
            &mut w,
        )
        .map_err(|e| e.to_string())
        .unwrap();
        plain.sample(200, &mut StdRng::seed_from_u64(round), &mut plain_batch, &mut ones);
        assert_eq!(batch, plain_batch, "scoring does not change the draws");
        let whole: Vec<Vec<f32>> = generations
            .iter()
            .map(|g| {
                let mut out = Vec::new();
                SetScorer::score(&mut reweighter, &g.features, &g.rollout, &g.depth, &mut out)
                    .map_err(|e| e.to_string())
                    .unwrap();
                out
            })
            .collect();
        for (r, &at) in batch.indices.iter().enumerate() {
            let (g, transition) = (at / (6 * K), at % (6 * K));
            assert_eq!(w[r], whole[g][transition / K], "round {round}, draw {r}");
        }
        assert!(w.iter().any(|&x| x != w[0]), "weights differ between sets");
        // New statistics change every weight: the next round must rescore.
        reweighter.observe(&rollouts(9, &mut rng));
    }
}

/// Normalised weights average 1 and keep their ratios; zero weights stay zero.
#[test]
fn normalized_weights_average_one() {
    use rewsac_common::algo::pool::normalize_mean;
    let mut w = [1e-6f32, 3e-6, 2e-6, 2e-6];
    normalize_mean(&mut w);
    let mean = w.iter().sum::<f32>() / 4.0;
    assert!((mean - 1.0).abs() < 1e-6, "{w:?}");
    assert!((w[1] / w[0] - 3.0).abs() < 1e-5, "{w:?}");
    let mut zeros = [0.0f32; 3];
    normalize_mean(&mut zeros);
    assert_eq!(zeros, [0.0; 3]);
}
