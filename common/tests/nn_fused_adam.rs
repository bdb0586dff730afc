//! Adam fused into the backward pass ([`GaussianMlp::backward_step`]) gives, bit for bit, the
//! parameters, moments, deltas and non-weight gradients of the backward pass followed by a
//! separate Adam step, and leaves the weight matrices' gradients unwritten.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::nn::*;

/// Three training steps of `net` both ways from one start; every value must agree exactly.
fn fused_equals_separate<T: Scalar>(net: &GaussianMlp, n: usize, decay: Option<WeightDecay>) {
    let mut rng = StdRng::seed_from_u64(7);
    let mut p = vec![T::zero(); net.num_params()];
    net.init(&mut p, Init::XavierUniform, &mut rng);
    let mut uniform =
        |len: usize| (0..len).map(|_| T::of(rng.random_range(-1.0..1.0))).collect::<Vec<T>>();
    let (x, target) = (uniform(net.in_dim() * n), uniform(net.out_dim() * n));
    let config = AdamConfig { lr: 1e-2, ..AdamConfig::default() };
    let adam = Adam::new(config, p.len()).with_layer_decay(net.layout(), 0, |_| decay);
    let coef = T::of(0.01);
    let d = net.out_dim() * n;
    // (parameters, gradient, Adam, cache, ∂L/∂μ, ∂L/∂logvar) of one way of stepping.
    // The fused step's gradient starts as a sentinel: its weight ranges must stay so.
    let sentinel = T::of(-7.25);
    let fresh = |g0| (p.clone(), vec![g0; p.len()], adam.clone(), GaussianCache::default());
    let weights: Vec<_> = net
        .layout()
        .params()
        .iter()
        .filter(|q| q.name.ends_with(".weight"))
        .map(|q| q.range())
        .collect();
    assert!(!weights.is_empty(), "the layout names its weight matrices");
    let in_weight = |i: usize| weights.iter().any(|w| w.contains(&i));
    let (mut sep, mut fused) = (fresh(T::zero()), fresh(sentinel));
    let (mut dm, mut dl) = (vec![T::zero(); d], vec![T::zero(); d]);
    for step in 0..3 {
        let (p, g, adam, cache) = &mut sep;
        net.forward(p, &x, n, cache);
        gaussian_nll(&cache.mean, &cache.logvar, &target, &mut dm, &mut dl);
        net.backward(p, cache, &dm, &dl, g);
        let separate_penalty = net.head().bound_penalty(p, coef, g);
        adam.step(p, g);

        let (p, g, adam, cache) = &mut fused;
        net.forward(p, &x, n, cache);
        gaussian_nll(&cache.mean, &cache.logvar, &target, &mut dm, &mut dl);
        let penalty = net.backward_step(p, cache, (&dm, &dl), coef, g, adam);

        assert_eq!(penalty, separate_penalty, "step {step}: bound penalty");
        let bits = |v: &[T]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
        for (i, (&got, &want)) in fused.1.iter().zip(&sep.1).enumerate() {
            let want = if in_weight(i) { sentinel } else { want };
            assert_eq!(got.f64().to_bits(), want.f64().to_bits(), "step {step}: g[{i}]");
        }
        for l in 0..net.mlp().layers().len() {
            let (got, want) = (fused.3.mlp.delta(l), sep.3.mlp.delta(l));
            assert_eq!(bits(got), bits(want), "step {step}: layer {l}'s delta");
        }
        assert_eq!(bits(&fused.0), bits(&sep.0), "step {step}: parameters");
        assert_eq!(fused.2, sep.2, "step {step}: Adam's moments and step count");
    }
    assert_ne!(sep.0, p, "the steps moved the parameters");
}

#[test]
fn fused_adam_is_the_separate_step_in_f64() {
    // Widths that leave partial tiles in every direction of the portable kernel.
    let net = GaussianMlp::new(7, &[13, 9], 5, Activation::Silu);
    fused_equals_separate::<f64>(&net, 11, None);
    fused_equals_separate::<f64>(&net, 11, Some(WeightDecay::L2(1e-2)));
    fused_equals_separate::<f64>(&net, 11, Some(WeightDecay::Decoupled(1e-2)));
    let wide = GaussianMlp::new(3, &[6, Linear::IN_PLACE_MAX_OUT + 3, 4], 2, Activation::Silu);
    fused_equals_separate::<f64>(&wide, 5, None);
}

#[test]
fn fused_adam_is_the_separate_step_in_f32() {
    // The dynamics model's shape (full 32 × 12 tiles, 16-row tails, 36 outputs) and a ragged
    // one; MBPO's L2 decay per layer.
    let model = GaussianMlp::new(23, &[200, 200, 200, 200], 18, Activation::Silu);
    let ragged = GaussianMlp::new(7, &[45, 19], 5, Activation::Silu);
    for decay in [None, Some(WeightDecay::L2(5e-5)), Some(WeightDecay::Decoupled(1e-2))] {
        fused_equals_separate::<f32>(&model, 256, decay);
        fused_equals_separate::<f32>(&ragged, 37, decay);
    }
    // A layer wider than one pass of its dx product keeps its delta out of place; a tanh
    // network keeps no slopes at all.
    let wide = GaussianMlp::new(5, &[40, Linear::IN_PLACE_MAX_OUT + 20, 30], 3, Activation::Silu);
    fused_equals_separate::<f32>(&wide, 19, None);
    let tanh = GaussianMlp::new(5, &[40, 30], 3, Activation::Tanh);
    fused_equals_separate::<f32>(&tanh, 19, None);
    // Products split by columns over two threads: each half's store updates its own columns.
    with_gemm_threads(2, || fused_equals_separate::<f32>(&model, 256, Some(WeightDecay::L2(5e-5))));
}

#[test]
fn an_optimiser_of_another_length_is_refused_before_any_parameter_moves() {
    let net = GaussianMlp::new(3, &[8], 2, Activation::Silu);
    let mut p = vec![0.0f64; net.num_params()];
    net.init(&mut p, Init::XavierUniform, &mut StdRng::seed_from_u64(1));
    let (x, before) = (vec![0.5; 3 * 4], p.clone());
    let mut cache = GaussianCache::default();
    net.forward(&p, &x, 4, &mut cache);
    let (dm, dl) = (vec![0.1; 2 * 4], vec![0.1; 2 * 4]);
    let mut g = vec![0.0; p.len()];
    let mut adam = Adam::new(AdamConfig::default(), p.len() + 1);
    let refused = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        net.backward_step(&mut p, &mut cache, (&dm, &dl), 0.0, &mut g, &mut adam)
    }));
    let message = refused.expect_err("a mismatched optimiser must be refused");
    let text = message.downcast_ref::<String>().map_or("", String::as_str);
    assert!(text.contains("Adam over"), "unexpected message: {text}");
    assert_eq!(p, before, "no parameter may move");
    assert_eq!(adam.steps(), 0, "the optimiser may not advance");
}
