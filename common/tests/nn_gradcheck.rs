//! Finite-difference checks (f64, central differences, relative error ≤ 1e-6) of the network
//! core: layers, activations, MLP parameter and input gradients, losses, per-sample dots.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::nn::gradcheck::assert_gradient;
use rewsac_common::nn::{Activation, Init, Mlp, MlpCache, gaussian_nll, mse};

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
fn backward_accumulates_into_the_gradient() {
    let mut rng = StdRng::seed_from_u64(5);
    let mlp = Mlp::new(&[3, 8, 2], Activation::Tanh, Activation::Identity);
    let p = randn(&mut rng, mlp.num_params());
    let x = randn(&mut rng, 3 * 6);
    let c = randn(&mut rng, 2 * 6);
    let mut cache = MlpCache::default();
    let mut once = vec![0.0; p.len()];
    mlp.forward(&p, &x, 6, &mut cache);
    mlp.backward(&p, &mut cache, &c, &mut once, None);
    let mut twice = vec![0.0; p.len()];
    mlp.backward(&p, &mut cache, &c, &mut twice, None);
    mlp.backward(&p, &mut cache, &c, &mut twice, None);
    for (a, b) in once.iter().zip(&twice) {
        assert!((2.0 * a - b).abs() < 1e-12);
    }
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
