//! Finite-difference checks (f64, central differences, relative error ≤ 1e-6) of the network
//! core: layers, activations, MLP parameter and input gradients, losses, per-sample dots.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::nn::gradcheck::assert_gradient;
use rewsac_common::nn::{Activation, Init, Mlp, MlpCache, Scalar, gaussian_nll, mse};

const TOL: f64 = 1e-6;

fn randn(rng: &mut StdRng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// L = Σ c ⊙ mlp(p, x): a generic scalar loss whose output gradient is `c`.
fn loss(mlp: &Mlp, p: &[f64], x: &[f64], n: usize, c: &[f64]) -> f64 {
    let mut cache = MlpCache::default();
    let y = mlp.forward(p, x, n, &mut cache);
    y.iter().zip(c).map(|(y, c)| y * c).sum()
}

fn check_mlp(hidden: Activation, output: Activation, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (n, dims) = (5, [4, 7, 6, 3]);
    let mlp = Mlp::new(&dims, hidden, output);
    let mut p = vec![0.0; mlp.num_params()];
    mlp.init(&mut p, Init::XavierUniform, Some(0.3), &mut rng);
    // Non-zero biases everywhere, so their gradients are exercised away from symmetric points.
    for v in p.iter_mut() {
        *v += 0.05 * rng.random_range(-1.0..1.0);
    }
    let x = randn(&mut rng, dims[0] * n);
    let c = randn(&mut rng, dims[3] * n);
    let mut cache = MlpCache::default();
    mlp.forward(&p, &x, n, &mut cache);
    let mut g = vec![0.0; p.len()];
    let mut dx = vec![0.0; x.len()];
    mlp.backward(&p, &mut cache, &c, &mut g, Some(&mut dx));
    let what = format!("MLP {hidden:?}/{output:?}");
    assert_gradient(&format!("{what} dθ"), &mut |q| loss(&mlp, q, &x, n, &c), &p, &g, TOL);
    assert_gradient(&format!("{what} dx"), &mut |xx| loss(&mlp, &p, xx, n, &c), &x, &dx, TOL);
}

#[test]
fn mlp_gradients_for_every_activation() {
    use Activation::*;
    for (i, hidden) in [Relu, Silu, Tanh, Sigmoid, Identity].into_iter().enumerate() {
        check_mlp(hidden, Identity, 10 + i as u64);
    }
    for (i, output) in [Tanh, Sigmoid, Silu].into_iter().enumerate() {
        check_mlp(Activation::Silu, output, 20 + i as u64);
    }
}

#[test]
fn single_linear_layer_gradient() {
    check_mlp(Activation::Identity, Activation::Identity, 3);
    let mut rng = StdRng::seed_from_u64(4);
    let mlp = Mlp::new(&[3, 2], Activation::Relu, Activation::Identity);
    let mut p = randn(&mut rng, mlp.num_params());
    p[0] = 0.7;
    let x = randn(&mut rng, 3 * 4);
    let c = randn(&mut rng, 2 * 4);
    let mut cache = MlpCache::default();
    mlp.forward(&p, &x, 4, &mut cache);
    let mut g = vec![0.0; p.len()];
    mlp.backward(&p, &mut cache, &c, &mut g, None);
    assert_gradient("linear dθ", &mut |q| loss(&mlp, q, &x, 4, &c), &p, &g, TOL);
}

#[test]
fn backward_overwrites_the_gradient() {
    // Whatever the gradient buffer held (here NaN, or a previous gradient), backward writes
    // every value of it: in f64 (portable kernel) and in f32 (AVX-512 kernel where present).
    fn check<T: Scalar>(rng: &mut StdRng) {
        let mlp = Mlp::new(&[3, 40, 2], Activation::Tanh, Activation::Identity);
        let of = |v: Vec<f64>| v.into_iter().map(T::of).collect::<Vec<T>>();
        let p = of(randn(rng, mlp.num_params()));
        let (x, c) = (of(randn(rng, 3 * 6)), of(randn(rng, 2 * 6)));
        let mut cache = MlpCache::default();
        mlp.forward(&p, &x, 6, &mut cache);
        let mut from_zero = vec![T::zero(); p.len()];
        mlp.backward(&p, &mut cache, &c, &mut from_zero, None);
        let mut from_nan = vec![T::of(f64::NAN); p.len()];
        mlp.backward(&p, &mut cache, &c, &mut from_nan, None);
        assert_eq!(from_nan, from_zero);
        mlp.backward(&p, &mut cache, &c, &mut from_nan, None);
        assert_eq!(from_nan, from_zero);
    }
    let mut rng = StdRng::seed_from_u64(5);
    check::<f64>(&mut rng);
    check::<f32>(&mut rng);
}

#[test]
fn mse_gradient() {
    let mut rng = StdRng::seed_from_u64(6);
    let pred = randn(&mut rng, 12);
    let target = randn(&mut rng, 12);
    let mut g = vec![0.0; 12];
    mse(&pred, &target, &mut g);
    let mut scratch = vec![0.0; 12];
    assert_gradient("mse", &mut |p| mse(p, &target, &mut scratch), &pred, &g, TOL);
}

#[test]
fn gaussian_nll_gradients() {
    let mut rng = StdRng::seed_from_u64(7);
    let (mean, logvar, target) = (randn(&mut rng, 10), randn(&mut rng, 10), randn(&mut rng, 10));
    let (mut gm, mut gl) = (vec![0.0; 10], vec![0.0; 10]);
    gaussian_nll(&mean, &logvar, &target, &mut gm, &mut gl);
    let (mut s1, mut s2) = (vec![0.0; 10], vec![0.0; 10]);
    assert_gradient(
        "nll dμ",
        &mut |m| gaussian_nll(m, &logvar, &target, &mut s1, &mut s2),
        &mean,
        &gm,
        TOL,
    );
    assert_gradient(
        "nll dlogvar",
        &mut |l| gaussian_nll(&mean, l, &target, &mut s1, &mut s2),
        &logvar,
        &gl,
        TOL,
    );
}

#[test]
fn per_group_dots_equal_brute_force_per_group_gradients() {
    let mut rng = StdRng::seed_from_u64(8);
    let n = 9;
    let mlp = Mlp::new(&[5, 12, 10, 2], Activation::Silu, Activation::Identity);
    let p = randn(&mut rng, mlp.num_params());
    let v = randn(&mut rng, mlp.num_params());
    let x = randn(&mut rng, 5 * n);
    let c = randn(&mut rng, 2 * n);
    let groups = [vec![0, 3, 4], vec![1, 2], vec![5, 6, 7, 8]];
    // Fast path: one backward, then per-sample dots, summed per group.
    let mut cache = MlpCache::default();
    mlp.forward(&p, &x, n, &mut cache);
    let mut g = vec![0.0; p.len()];
    mlp.backward(&p, &mut cache, &c, &mut g, None);
    let mut per_sample = vec![0.0; n];
    mlp.sample_dots(&v, &cache, &mut Vec::new(), &mut per_sample);
    // Brute force: the full gradient of each group's loss, dotted with v.
    for group in &groups {
        let mut c_group = vec![0.0; 2 * n];
        for &r in group {
            c_group[2 * r..2 * r + 2].copy_from_slice(&c[2 * r..2 * r + 2]);
        }
        let mut gg = vec![0.0; p.len()];
        mlp.backward(&p, &mut cache, &c_group, &mut gg, None);
        let brute: f64 = gg.iter().zip(&v).map(|(a, b)| a * b).sum();
        let fast: f64 = group.iter().map(|&r| per_sample[r]).sum();
        assert!(
            (brute - fast).abs() <= 1e-12 * brute.abs().max(1.0),
            "group {group:?}: {brute} vs {fast}"
        );
    }
}

#[test]
fn gaussian_head_soft_bounds_gradients() {
    use rewsac_common::nn::{GaussianHead, ParamLayout};
    let mut rng = StdRng::seed_from_u64(9);
    let (d, n) = (3, 4);
    let mut layout = ParamLayout::new();
    let head = GaussianHead::new(&mut layout, d);
    let mut p = vec![0.0; layout.len()];
    head.init(&mut p);
    for v in p.iter_mut() {
        *v += 0.3 * rng.random_range(-1.0..1.0);
    }
    // Raw log-variances inside, above (ρ ≫ max) and below (ρ ≪ min) the bounds.
    let mut raw: Vec<f64> = randn(&mut rng, 2 * d * n);
    raw[d] = 2.5;
    raw[2 * d + d + 1] = -13.0;
    let target = randn(&mut rng, d * n);
    let run = |p: &[f64], raw: &[f64], mut grads: Option<(&mut [f64], &mut [f64])>| -> f64 {
        let (mut mean, mut logvar) = (vec![0.0; d * n], vec![0.0; d * n]);
        head.forward(p, raw, n, &mut mean, &mut logvar);
        let (mut gm, mut gl) = (vec![0.0; d * n], vec![0.0; d * n]);
        let nll = gaussian_nll(&mean, &logvar, &target, &mut gm, &mut gl);
        // The backward pass writes the bounds' gradients; the penalty adds to them after.
        let mut gp = vec![f64::NAN; p.len()];
        if let Some((_, d_raw)) = grads.as_mut() {
            head.backward(p, raw, n, &gm, &gl, &mut gp, d_raw);
        }
        let penalty = head.bound_penalty(p, 0.01, &mut gp);
        if let Some((g, _)) = grads {
            g.copy_from_slice(&gp);
        }
        nll + penalty
    };
    let (mut g, mut d_raw) = (vec![0.0; p.len()], vec![0.0; raw.len()]);
    run(&p, &raw, Some((&mut g, &mut d_raw)));
    assert_gradient("Gaussian head d(max, min)", &mut |q| run(q, &raw, None), &p, &g, TOL);
    assert_gradient("Gaussian head d raw", &mut |r| run(&p, r, None), &raw, &d_raw, TOL);
    // Extreme raw values land at the bounds: at least min (equal once softplus underflows), at most e^-(max-min) above max.
    let (mut mean, mut logvar) = (vec![0.0; d * n], vec![0.0; d * n]);
    head.forward(&p, &[0.0, 0.0, 0.0, 1e3, -1e3, 0.0], 1, &mut mean, &mut logvar);
    assert!((logvar[0] - p[head.max]).abs() < 1e-3, "{logvar:?}");
    assert!(logvar[1] >= p[head.min + 1] && logvar[1] - p[head.min + 1] < 1e-3, "{logvar:?}");
}

#[test]
fn tanh_gaussian_log_prob_and_reparameterised_sample_gradients() {
    use rewsac_common::nn::TanhGaussian;
    let mut rng = StdRng::seed_from_u64(10);
    let (a_dim, n) = (3, 4);
    let policy = TanhGaussian { act_dim: a_dim, squash_epsilon: 0.0 };
    let raw: Vec<f64> = (0..2 * a_dim * n)
        .map(|i| {
            if (i / a_dim) % 2 == 1 {
                rng.random_range(-1.5..0.5)
            } else {
                rng.random_range(-1.0..1.0)
            }
        })
        .collect();
    let eps = randn(&mut rng, a_dim * n);
    let (ca, cl) = (randn(&mut rng, a_dim * n), randn(&mut rng, n));
    for temperature in [1.0, 10.0] {
        let objective = |r: &[f64]| {
            let (mut a, mut lp) = (vec![0.0; a_dim * n], vec![0.0; n]);
            policy.sample(r, &eps, n, temperature, &mut a, &mut lp);
            a.iter().zip(&ca).map(|(a, c)| a * c).sum::<f64>()
                + lp.iter().zip(&cl).map(|(l, c)| l * c).sum::<f64>()
        };
        let mut d_raw = vec![0.0; raw.len()];
        policy.backward(&raw, &eps, n, temperature, &ca, &cl, &mut d_raw);
        assert_gradient(
            &format!("policy λ={temperature}"),
            &mut |r| objective(r),
            &raw,
            &d_raw,
            TOL,
        );
        // log π against the change-of-variables formula written naively.
        let (mut a, mut lp) = (vec![0.0; a_dim * n], vec![0.0; n]);
        policy.sample(&raw, &eps, n, temperature, &mut a, &mut lp);
        for r in 0..n {
            let mut expected = 0.0;
            for i in 0..a_dim {
                let (mu, ls, e) =
                    (raw[r * 2 * a_dim + i], raw[r * 2 * a_dim + a_dim + i], eps[r * a_dim + i]);
                let std = temperature.sqrt() * ls.exp();
                let u = mu + std * e;
                let gauss = -0.5 * ((u - mu) / std).powi(2)
                    - std.ln()
                    - 0.5 * (2.0 * std::f64::consts::PI).ln();
                expected += gauss - (1.0 - u.tanh().powi(2)).ln();
                assert_eq!(a[r * a_dim + i], u.tanh());
            }
            assert!((lp[r] - expected).abs() < 1e-10, "log π {} vs {expected}", lp[r]);
        }
    }
    // A clamped log-std passes no gradient; the mode is tanh μ.
    let mut raw_clamped = raw.clone();
    raw_clamped[a_dim] = 5.0;
    let mut d_raw = vec![0.0; raw.len()];
    policy.backward(&raw_clamped, &eps, n, 1.0, &ca, &cl, &mut d_raw);
    assert_eq!(d_raw[a_dim], 0.0);
    let mut mode = vec![0.0; a_dim * n];
    policy.mode(&raw, n, &mut mode);
    assert_eq!(mode[0], raw[0].tanh());
}

#[test]
fn gru_gradients_through_time() {
    use rewsac_common::nn::{Gru, GruCache, ParamLayout};
    let mut rng = StdRng::seed_from_u64(11);
    let (i_dim, h_dim, n, steps) = (3, 4, 3, 5);
    let mut layout = ParamLayout::new();
    let gru = Gru::new(&mut layout, "gru", 0, i_dim, h_dim);
    let mut p = vec![0.0; layout.len()];
    let mut init_rng = StdRng::seed_from_u64(12);
    gru.init(&mut p, &mut init_rng);
    for v in p.iter_mut() {
        *v *= 2.0; // larger weights: saturating gates and a longer memory get exercised
    }
    let x = randn(&mut rng, i_dim * n * steps);
    let c = randn(&mut rng, h_dim * n * steps);
    let objective = |p: &[f64], x: &[f64]| {
        let mut cache = GruCache::default();
        gru.forward(p, x, n, steps, &mut cache);
        cache.hidden_states().iter().zip(&c).map(|(h, c)| h * c).sum::<f64>()
    };
    let mut cache = GruCache::default();
    gru.forward(&p, &x, n, steps, &mut cache);
    let (mut g, mut dx) = (vec![0.0; p.len()], vec![0.0; x.len()]);
    gru.backward(&p, &mut cache, &c, &mut g, Some(&mut dx));
    assert_gradient("GRU dθ", &mut |q| objective(q, &x), &p, &g, TOL);
    assert_gradient("GRU dx", &mut |xx| objective(&p, xx), &x, &dx, TOL);
    // Only the last step's output: the gradient still reaches the first input (through time).
    let mut c_last = vec![0.0; c.len()];
    c_last[(steps - 1) * h_dim * n..].copy_from_slice(&c[(steps - 1) * h_dim * n..]);
    let mut dx_last = vec![0.0; x.len()];
    gru.backward(&p, &mut cache, &c_last, &mut vec![0.0; p.len()], Some(&mut dx_last));
    assert!(dx_last[..i_dim * n].iter().any(|d| d.abs() > 1e-6), "no gradient through time");

    // The cell from a given state: gradients for the state too.
    let h0 = randn(&mut rng, h_dim * n);
    let from = |p: &[f64], h0: &[f64]| {
        let mut cache = GruCache::default();
        gru.forward_from(p, &x, Some(h0), n, steps, &mut cache);
        cache.hidden_states().iter().zip(&c).map(|(h, c)| h * c).sum::<f64>()
    };
    let mut cache = GruCache::default();
    gru.forward_from(&p, &x, Some(&h0), n, steps, &mut cache);
    let mut g = vec![0.0; p.len()];
    gru.backward(&p, &mut cache, &c, &mut g, None);
    let dh0 = cache.initial_state_grad().to_vec();
    assert_gradient("GRU from h0 dθ", &mut |q| from(q, &h0), &p, &g, TOL);
    assert_gradient("GRU dh0", &mut |h| from(&p, h), &h0, &dh0, TOL);
}

#[test]
fn ensemble_gradients_and_indexed_evaluation() {
    use rewsac_common::nn::{Ensemble, GaussianMlp, IndexedScratch};
    let mut rng = StdRng::seed_from_u64(13);
    let member = GaussianMlp::new(4, &[6, 5], 2, Activation::Silu);
    let ens = Ensemble::new(member, 3);
    let mut p = vec![0.0; ens.num_params()];
    ens.init(&mut p, Init::XavierUniform, &mut StdRng::seed_from_u64(14));
    let counts = [2, 3, 1];
    let x = randn(&mut rng, 4 * 6);
    let target = randn(&mut rng, 2 * 6);
    let objective = |p: &[f64], grads: Option<&mut [f64]>| {
        let mut caches = Vec::new();
        ens.forward_grouped(p, &x, &counts, &mut caches);
        let (mut at, mut total) = (0, 0.0);
        let (mut dm, mut dl) = (Vec::new(), Vec::new());
        let mut g = vec![0.0; p.len()];
        for (b, &n) in counts.iter().enumerate() {
            let (mut gm, mut gl) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            total += gaussian_nll(
                &caches[b].mean,
                &caches[b].logvar,
                &target[2 * at..2 * (at + n)],
                &mut gm,
                &mut gl,
            );
            dm.push(gm);
            dl.push(gl);
            at += n;
        }
        if grads.is_some() {
            ens.backward_grouped(p, &mut caches, &dm, &dl, &mut g);
        }
        for b in 0..counts.len() {
            let r = ens.range(b);
            total += ens.member().head().bound_penalty(&p[r.clone()], 0.01, &mut g[r]);
        }
        if let Some(out) = grads {
            out.copy_from_slice(&g);
        }
        total
    };
    let mut g = vec![0.0; p.len()];
    objective(&p, Some(&mut g));
    assert_gradient("ensemble dθ", &mut |q| objective(q, None), &p, &g, TOL);
    // Inference (chunked, no cache) gives exactly the training forward's outputs.
    let mut caches = Vec::new();
    ens.forward_grouped(&p, &x, &counts, &mut caches);
    let (mut pm, mut pl) = (vec![0.0; 12], vec![0.0; 12]);
    let (mut scratch, mut raw) = (Default::default(), Vec::new());
    ens.predict_grouped(&p, &x, &counts, &mut pm, &mut pl, &mut scratch, &mut raw);
    let grouped_mean: Vec<f64> = caches.iter().flat_map(|c| c.mean.clone()).collect();
    let grouped_logvar: Vec<f64> = caches.iter().flat_map(|c| c.logvar.clone()).collect();
    assert_eq!(pm, grouped_mean);
    assert_eq!(pl, grouped_logvar);
    // Indexed evaluation: row r by member_of_row[r] equals each member run on that row alone.
    let member_of_row = [2, 0, 1, 0, 2, 1];
    let (mut mean, mut logvar) = (vec![0.0; 12], vec![0.0; 12]);
    ens.forward_indexed(
        &p,
        &x,
        &member_of_row,
        &mut mean,
        &mut logvar,
        &mut IndexedScratch::default(),
    );
    for (r, &b) in member_of_row.iter().enumerate() {
        let mut cache = Default::default();
        ens.member().forward(&p[ens.range(b)], &x[4 * r..4 * r + 4], 1, &mut cache);
        assert_eq!(&mean[2 * r..2 * r + 2], &cache.mean[..], "row {r}");
        assert_eq!(&logvar[2 * r..2 * r + 2], &cache.logvar[..], "row {r}");
    }
}

#[test]
fn tanh_gaussian_with_a_squash_epsilon_matches_its_formula_and_finite_differences() {
    use rewsac_common::nn::TanhGaussian;
    let mut rng = StdRng::seed_from_u64(11);
    let (a_dim, n, epsilon) = (2, 3, 1e-6);
    let policy = TanhGaussian { act_dim: a_dim, squash_epsilon: epsilon };
    // Means up to 9 saturate tanh, where ε changes the correction.
    let raw: Vec<f64> = (0..2 * a_dim * n)
        .map(|i| {
            if (i / a_dim) % 2 == 1 {
                rng.random_range(-1.5..0.0)
            } else {
                rng.random_range(-9.0..9.0)
            }
        })
        .collect();
    let eps = randn(&mut rng, a_dim * n);
    let (ca, cl) = (randn(&mut rng, a_dim * n), randn(&mut rng, n));
    let objective = |r: &[f64]| {
        let (mut a, mut lp) = (vec![0.0; a_dim * n], vec![0.0; n]);
        policy.sample(r, &eps, n, 1.0, &mut a, &mut lp);
        a.iter().zip(&ca).map(|(a, c)| a * c).sum::<f64>()
            + lp.iter().zip(&cl).map(|(l, c)| l * c).sum::<f64>()
    };
    let mut d_raw = vec![0.0; raw.len()];
    policy.backward(&raw, &eps, n, 1.0, &ca, &cl, &mut d_raw);
    assert_gradient("policy ε = 1e-6", &mut |r| objective(r), &raw, &d_raw, TOL);
    let (mut a, mut lp) = (vec![0.0; a_dim * n], vec![0.0; n]);
    policy.sample(&raw, &eps, n, 1.0, &mut a, &mut lp);
    for r in 0..n {
        let mut expected = 0.0;
        for i in 0..a_dim {
            let (mu, ls, e) =
                (raw[r * 2 * a_dim + i], raw[r * 2 * a_dim + a_dim + i], eps[r * a_dim + i]);
            let u = mu + ls.exp() * e;
            expected += -0.5 * e * e
                - ls
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - u.tanh().powi(2) + epsilon).ln();
        }
        assert!((lp[r] - expected).abs() < 1e-10, "log π {} vs {expected}", lp[r]);
    }
}
