//! Steady-state training steps allocate nothing, and networks learn what they should.
//!
//! A counting global allocator tallies this thread's allocations; after a warm-up step has
//! sized every buffer, a full step of each network kind must not allocate.

mod counting_alloc;

use counting_alloc::allocations_during;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::nn::*;

fn uniform(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

#[test]
fn training_steps_allocate_nothing_after_warm_up() {
    let mut rng = StdRng::seed_from_u64(1);
    // MLP + MSE + Adam.
    let mlp = Mlp::new(&[14, 64, 64, 1], Activation::Relu, Activation::Identity);
    let mut p = vec![0.0f32; mlp.num_params()];
    mlp.init(&mut p, Init::XavierUniform, None, &mut rng);
    let mut adam = Adam::new(AdamConfig::default(), p.len());
    let (x, y) = (uniform(&mut rng, 14 * 32), uniform(&mut rng, 32));
    let (mut cache, mut g, mut dy, mut dx) =
        (MlpCache::default(), vec![0.0; p.len()], vec![0.0; 32], vec![0.0; 14 * 32]);
    let (mut v_scratch, mut dots) = (Vec::new(), vec![0.0; 32]);
    let v = p.clone();
    let n = allocations_during(&mut || {
        let out = mlp.forward(&p, &x, 32, &mut cache);
        mse(out, &y, &mut dy);
        g.fill(0.0);
        mlp.backward(&p, &mut cache, &dy, &mut g, Some(&mut dx));
        mlp.sample_dots(&v, &cache, &mut v_scratch, &mut dots);
        adam.step(&mut p, &g);
    });
    assert_eq!(n, 0, "MLP step allocated {n} times");

    // Ensemble of Gaussian MLPs: grouped and indexed.
    let ens = Ensemble::new(GaussianMlp::new(8, &[32, 32], 6, Activation::Silu), 3);
    let mut pe = vec![0.0f32; ens.num_params()];
    ens.init(&mut pe, Init::XavierUniform, &mut rng);
    let xe = uniform(&mut rng, 8 * 30);
    let te = uniform(&mut rng, 6 * 30);
    let counts = [10, 10, 10];
    let (mut caches, mut ge) = (Vec::new(), vec![0.0; pe.len()]);
    let (mut dm, mut dl) = (vec![vec![0.0; 60]; 3], vec![vec![0.0; 60]; 3]);
    let members: Vec<usize> = (0..30).map(|r| (r * 7) % 3).collect();
    let (mut mean, mut logvar, mut scratch) =
        (vec![0.0; 180], vec![0.0; 180], IndexedScratch::default());
    let (mut predict, mut raw) = (PredictScratch::default(), Vec::new());
    let n = allocations_during(&mut || {
        ens.forward_grouped(&pe, &xe, &counts, &mut caches);
        for b in 0..3 {
            gaussian_nll(
                &caches[b].mean,
                &caches[b].logvar,
                &te[60 * b..60 * (b + 1)],
                &mut dm[b],
                &mut dl[b],
            );
        }
        ge.fill(0.0);
        ens.backward_grouped(&pe, &mut caches, &dm, &dl, &mut ge);
        ens.forward_indexed(&pe, &xe, &members, &mut mean, &mut logvar, &mut scratch);
        ens.predict_grouped(&pe, &xe, &counts, &mut mean, &mut logvar, &mut predict, &mut raw);
    });
    assert_eq!(n, 0, "ensemble step allocated {n} times");

    // One member's step with Adam inside its backward pass (the model trainer's).
    let member = ens.member();
    let mut pm = pe[..member.num_params()].to_vec();
    let mut gm = vec![0.0; pm.len()];
    let decay = |_| Some(WeightDecay::L2(1e-4));
    let mut adam_m =
        Adam::new(AdamConfig::default(), pm.len()).with_layer_decay(member.layout(), 0, decay);
    let (mut cache_m, tm) = (GaussianCache::default(), &te[..60]);
    let n = allocations_during(&mut || {
        member.forward(&pm, &xe[..80], 10, &mut cache_m);
        gaussian_nll(&cache_m.mean, &cache_m.logvar, tm, &mut dm[0], &mut dl[0]);
        let d = (&dm[0][..], &dl[0][..]);
        member.backward_step(&mut pm, &mut cache_m, d, 0.01, &mut gm, &mut adam_m);
    });
    assert_eq!(n, 0, "fused member step allocated {n} times");

    // GRU through time, and the policy head.
    let mut layout = ParamLayout::new();
    let gru = Gru::new(&mut layout, "gru", 0, 10, 16);
    let mut pg = vec![0.0f32; layout.len()];
    gru.init(&mut pg, &mut rng);
    let xg = uniform(&mut rng, 10 * 8 * 5);
    let dh = uniform(&mut rng, 16 * 8 * 5);
    let (mut gcache, mut gg) = (GruCache::default(), vec![0.0; pg.len()]);
    let policy = TanhGaussian { act_dim: 3, squash_epsilon: 0.0 };
    let (raw, eps) = (uniform(&mut rng, 6 * 16), uniform(&mut rng, 3 * 16));
    let (mut a, mut lp, mut d_raw) = (vec![0.0; 48], vec![0.0; 16], vec![0.0; 96]);
    let n = allocations_during(&mut || {
        gru.forward(&pg, &xg, 8, 5, &mut gcache);
        gru.backward(&pg, &mut gcache, &dh, &mut gg, None);
        policy.sample(&raw, &eps, 16, 1.0, &mut a, &mut lp);
        policy.backward(&raw, &eps, 16, 1.0, &a, &lp, &mut d_raw);
    });
    assert_eq!(n, 0, "GRU and policy steps allocated {n} times");
}

#[test]
fn the_counter_sees_allocations() {
    let n = allocations_during(&mut || {
        std::hint::black_box(vec![1u8; 10]);
    });
    assert_eq!(n, 2, "two calls after the warm-up, one Vec each");
}

#[test]
fn a_two_by_256_mlp_learns_a_known_regression() {
    // y = sin(2 x₀) + x₁ x₂ − 0.5 x₃² on U(−1, 1)⁴; f32 training, Adam 1e-3, batch 128.
    let target = |x: &[f32]| (2.0 * x[0]).sin() + x[1] * x[2] - 0.5 * x[3] * x[3];
    let mut rng = StdRng::seed_from_u64(7);
    let mlp = Mlp::new(&[4, 256, 256, 1], Activation::Relu, Activation::Identity);
    let mut p = vec![0.0f32; mlp.num_params()];
    mlp.init(&mut p, Init::XavierUniform, None, &mut rng);
    let mut adam = Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() }, p.len());
    let (mut cache, mut g, mut dy) = (MlpCache::default(), vec![0.0; p.len()], vec![0.0; 128]);
    let (mut x, mut y) = (vec![0.0; 4 * 128], vec![0.0; 128]);
    let batch = |rng: &mut StdRng, x: &mut [f32], y: &mut [f32]| {
        for r in 0..128 {
            for v in &mut x[4 * r..4 * r + 4] {
                *v = rng.random_range(-1.0..1.0);
            }
            y[r] = target(&x[4 * r..4 * r + 4]);
        }
    };
    let mut first_loss = None;
    for _ in 0..1500 {
        batch(&mut rng, &mut x, &mut y);
        let out = mlp.forward(&p, &x, 128, &mut cache);
        let loss = mse(out, &y, &mut dy);
        first_loss.get_or_insert(loss);
        g.fill(0.0);
        mlp.backward(&p, &mut cache, &dy, &mut g, None);
        adam.step(&mut p, &g);
    }
    // Held-out error against the variance of y (≈ 0.6).
    batch(&mut StdRng::seed_from_u64(99), &mut x, &mut y);
    let out = mlp.forward(&p, &x, 128, &mut cache);
    let test_mse = mse(out, &y, &mut dy);
    assert!(test_mse < 0.01, "held-out MSE {test_mse} (first training loss {first_loss:?})");
}

#[test]
fn the_vectorised_f32_gaussian_head_matches_the_f64_one() {
    let mut rng = StdRng::seed_from_u64(4);
    let (d, n) = (18, 37);
    let mut layout = ParamLayout::new();
    let head = GaussianHead::new(&mut layout, d);
    let mut p64 = vec![0.0f64; layout.len()];
    head.init(&mut p64);
    let raw32: Vec<f32> = (0..2 * d * n).map(|_| rng.random_range(-12.0..3.0)).collect();
    let dm32 = uniform(&mut rng, d * n);
    let dl32 = uniform(&mut rng, d * n);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let widen = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let (raw64, dm64, dl64) = (widen(&raw32), widen(&dm32), widen(&dl32));
    let (mut m32, mut l32, mut m64, mut l64) =
        (vec![0.0f32; d * n], vec![0.0f32; d * n], vec![0.0; d * n], vec![0.0; d * n]);
    head.forward(&p32, &raw32, n, &mut m32, &mut l32);
    head.forward(&p64, &raw64, n, &mut m64, &mut l64);
    let (mut g32, mut r32, mut g64, mut r64) = (
        vec![0.0f32; p32.len()],
        vec![0.0f32; 2 * d * n],
        vec![0.0; p64.len()],
        vec![0.0; 2 * d * n],
    );
    head.backward(&p32, &raw32, n, &dm32, &dl32, &mut g32, &mut r32);
    head.backward(&p64, &raw64, n, &dm64, &dl64, &mut g64, &mut r64);
    let close = |a: &[f32], b: &[f64], tol: f64| {
        a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() <= tol * (1.0 + y.abs()))
    };
    assert!(close(&m32, &m64, 0.0) && close(&l32, &l64, 1e-6), "forward");
    assert!(close(&r32, &r64, 1e-5) && close(&g32, &g64, 1e-5), "backward");
}

#[test]
fn the_vectorised_f32_gru_matches_the_f64_one() {
    let mut rng = StdRng::seed_from_u64(5);
    let (i_dim, h_dim, n, steps) = (7, 19, 13, 4);
    let mut layout = ParamLayout::new();
    let gru = Gru::new(&mut layout, "gru", 0, i_dim, h_dim);
    let mut p64 = vec![0.0f64; layout.len()];
    gru.init(&mut p64, &mut rng);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let (x32, h032, dh32) = (
        uniform(&mut rng, i_dim * n * steps),
        uniform(&mut rng, h_dim * n),
        uniform(&mut rng, h_dim * n * steps),
    );
    let widen = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let (x64, h064, dh64) = (widen(&x32), widen(&h032), widen(&dh32));
    let (mut c32, mut c64) = (GruCache::default(), GruCache::default());
    gru.forward_from(&p32, &x32, Some(&h032), n, steps, &mut c32);
    gru.forward_from(&p64, &x64, Some(&h064), n, steps, &mut c64);
    let (mut g32, mut g64) = (vec![0.0f32; p32.len()], vec![0.0f64; p64.len()]);
    let (mut dx32, mut dx64) = (vec![0.0f32; x32.len()], vec![0.0f64; x64.len()]);
    gru.backward(&p32, &mut c32, &dh32, &mut g32, Some(&mut dx32));
    gru.backward(&p64, &mut c64, &dh64, &mut g64, Some(&mut dx64));
    let close = |a: &[f32], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() <= 1e-5 * (1.0 + y.abs()))
    };
    assert!(close(c32.hidden_states(), c64.hidden_states()), "hidden states");
    assert!(close(&g32, &g64) && close(&dx32, &dx64), "gradients");
    assert!(close(c32.initial_state_grad(), c64.initial_state_grad()), "state gradient");
}

#[test]
fn the_vectorised_f32_gaussian_nll_matches_the_f64_one() {
    let mut rng = StdRng::seed_from_u64(6);
    let n = 1000 + 7;
    let (m32, lv32, t32) = (uniform(&mut rng, n), uniform(&mut rng, n), uniform(&mut rng, n));
    let widen = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let (m64, lv64, t64) = (widen(&m32), widen(&lv32), widen(&t32));
    let (mut gm32, mut gl32, mut gm64, mut gl64) =
        (vec![0.0f32; n], vec![0.0f32; n], vec![0.0; n], vec![0.0; n]);
    let l32 = gaussian_nll(&m32, &lv32, &t32, &mut gm32, &mut gl32);
    let l64 = gaussian_nll(&m64, &lv64, &t64, &mut gm64, &mut gl64);
    assert!((l32 as f64 - l64).abs() < 1e-5 * (1.0 + l64.abs()), "{l32} vs {l64}");
    let close = |a: &[f32], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() <= 1e-6 * (1.0 + y.abs()))
    };
    assert!(close(&gm32, &gm64) && close(&gl32, &gl64), "gradients");
}

#[test]
fn f32_and_f64_networks_agree() {
    let mut rng = StdRng::seed_from_u64(3);
    let mlp = Mlp::new(&[6, 32, 32, 4], Activation::Silu, Activation::Tanh);
    let mut p64 = vec![0.0f64; mlp.num_params()];
    mlp.init(&mut p64, Init::XavierUniform, Some(0.1), &mut rng);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let x32 = uniform(&mut rng, 6 * 10);
    let x64: Vec<f64> = x32.iter().map(|&v| v as f64).collect();
    let (mut c32, mut c64) = (MlpCache::default(), MlpCache::default());
    let y32 = mlp.forward(&p32, &x32, 10, &mut c32).to_vec();
    let mut predicted = vec![0.0f32; 40];
    mlp.predict(&p32, &x32, 10, &mut predicted, &mut PredictScratch::default());
    assert_eq!(predicted, y32, "predict is the forward pass without its cache");
    let y64 = mlp.forward(&p64, &x64, 10, &mut c64).to_vec();
    for (a, b) in y32.iter().zip(&y64) {
        assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
    }
}
