//! Speed of the network core (criterion). Throughput is in FLOPs, so criterion's `elem/s` is
//! FLOP/s; `peak/fma` measures this core's fp32 FMA peak in the same run (16 independent
//! 512-bit FMA chains, or 12 of 256 bits where the GEMM runs its AVX2 kernel), the denominator
//! of the "% of peak" in the closing notes.
//!
//! `cargo bench -p rewsac-common --bench nn` (pin with `taskset -c 1`).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::model::each_member;
use rewsac_common::algo::sac::{Sac, SacBatch, SacNets};
use rewsac_common::nn::*;

fn uniform(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_chains(iters: usize) -> f32 {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_set1_ps(1.0); 16];
    let (a, b) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-7));
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    let mut total = _mm512_setzero_ps();
    for x in acc {
        total = _mm512_add_ps(total, x);
    }
    _mm512_reduce_add_ps(total)
}

/// The AVX2 peak: 12 independent 256-bit FMA chains (two FMA ports of latency 4–5 need at
/// least 10 in flight; 12 leave registers for the two constants).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_chains_avx2(iters: usize) -> f32 {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_set1_ps(1.0); 12];
    let (a, b) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = _mm256_fmadd_ps(*x, a, b);
        }
    }
    let mut lanes = [0.0f32; 8];
    let total = acc.iter().fold(_mm256_setzero_ps(), |t, &x| _mm256_add_ps(t, x));
    // SAFETY: `lanes` holds 8 values.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), total) };
    lanes.iter().sum()
}

/// `peak/fma`: the FMA peak of the widest vectors the GEMM kernel uses here (512-bit with
/// AVX-512, else 256-bit with AVX2).
fn peak(c: &mut Criterion) {
    let mut g = c.benchmark_group("peak");
    let iters = 100_000;
    // The kernel the GEMM picked names the vectors to measure (its CPU features are detected).
    match gemm_kernel() {
        "avx512" => {
            g.throughput(Throughput::Elements((iters * 16 * 16 * 2) as u64));
            // SAFETY: the AVX-512 kernel runs only where AVX-512F was detected.
            g.bench_function("fma", |b| b.iter(|| unsafe { fma_chains(black_box(iters)) }));
        }
        "avx2" => {
            g.throughput(Throughput::Elements((iters * 12 * 8 * 2) as u64));
            // SAFETY: the AVX2 kernel runs only where AVX2 and FMA were detected.
            g.bench_function("fma", |b| b.iter(|| unsafe { fma_chains_avx2(black_box(iters)) }));
        }
        _ => {}
    }
    g.finish();
}

fn gemm_shapes(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(1);
    let mut g = c.benchmark_group("gemm");
    for (m, k, n) in
        [(256, 256, 256), (200, 200, 256), (200, 200, 1024), (256, 14, 256), (14, 256, 256)]
    {
        let (a, b) = (uniform(&mut rng, m * k), uniform(&mut rng, k * n));
        let mut out = vec![0.0f32; m * n];
        g.throughput(Throughput::Elements((2 * m * k * n) as u64));
        g.bench_function(format!("rewsac {m}x{k}x{n}"), |bch| {
            bch.iter(|| {
                gemm(
                    1.0,
                    Mat::col_major(&a, m, k),
                    Mat::col_major(&b, k, n),
                    0.0,
                    &mut MatMut::col_major(&mut out, m, n),
                )
            })
        });
        g.bench_function(format!("matrixmultiply {m}x{k}x{n}"), |bch| {
            bch.iter(|| unsafe {
                matrixmultiply::sgemm(
                    m,
                    k,
                    n,
                    1.0,
                    a.as_ptr(),
                    1,
                    m as isize,
                    b.as_ptr(),
                    1,
                    k as isize,
                    0.0,
                    out.as_mut_ptr(),
                    1,
                    m as isize,
                )
            })
        });
    }
    // A SiLU layer's forward product with its activation fused into the store, against the
    // product followed by the activation as a pass of its own.
    let (m, k, n) = (200, 200, 256);
    let layer = Linear::new(&mut ParamLayout::new(), "layer", 0, k, m);
    let p = uniform(&mut rng, m * k + m);
    let x = uniform(&mut rng, k * n);
    let (mut z, mut y) = (vec![0.0f32; m * n], vec![0.0f32; m * n]);
    g.throughput(Throughput::Elements((2 * m * k * n) as u64));
    g.bench_function("linear 200x200x256 silu fused", |bch| {
        bch.iter(|| layer.forward_activated(&p, &x, n, Activation::Silu, &mut z, &mut y))
    });
    g.bench_function("linear 200x200x256 silu separate", |bch| {
        bch.iter(|| {
            layer.forward(&p, &x, n, &mut z);
            Activation::Silu.forward(&z, &mut y);
        })
    });
    g.bench_function("linear 200x200x256 no activation", |bch| {
        bch.iter(|| layer.forward(&p, &x, n, &mut z))
    });
    g.finish();
}

/// The GEMMs of one MLP training step (forward, dW, dx except at the input), nothing else.
/// With `kept`, the backward pass writes its gradients into buffers of their own, as a training
/// step must (it keeps every layer's output for dW, and the meta-gradient reads the gradients
/// afterwards); without, each dx overwrites the forward output it replaces, a working set half
/// the size.
struct GemmSequence {
    dims: Vec<usize>,
    n: usize,
    acts: Vec<Vec<f32>>,
    weights: Vec<Vec<f32>>,
    grads: Vec<Vec<f32>>,
    deltas: Option<Vec<Vec<f32>>>,
}

impl GemmSequence {
    fn new(dims: &[usize], n: usize, kept: bool) -> Self {
        let buffers = || dims.iter().map(|d| vec![0.5; d * n]).collect::<Vec<_>>();
        let weights: Vec<Vec<f32>> = dims.windows(2).map(|d| vec![0.01; d[0] * d[1]]).collect();
        let deltas = kept.then(buffers);
        Self { dims: dims.to_vec(), n, acts: buffers(), grads: weights.clone(), weights, deltas }
    }

    fn run(&mut self) {
        let (d, n, layers) = (&self.dims, self.n, self.dims.len() - 1);
        for l in 0..layers {
            let (lo, hi) = self.acts.split_at_mut(l + 1);
            let w = Mat::col_major(&self.weights[l], d[l + 1], d[l]);
            gemm(
                1.0,
                w,
                Mat::col_major(&lo[l], d[l], n),
                0.0,
                &mut MatMut::col_major(&mut hi[0], d[l + 1], n),
            );
        }
        for l in (0..layers).rev() {
            let w = Mat::col_major(&self.weights[l], d[l + 1], d[l]);
            let g = &mut MatMut::col_major(&mut self.grads[l], d[l + 1], d[l]);
            match &mut self.deltas {
                // dy and dx in the kept gradient buffers; x is the forward output.
                Some(deltas) => {
                    let (lo, hi) = deltas.split_at_mut(l + 1);
                    let dy = Mat::col_major(&hi[0], d[l + 1], n);
                    gemm(1.0, dy, Mat::col_major(&self.acts[l], d[l], n).t(), 0.0, g);
                    if l > 0 {
                        gemm(1.0, w.t(), dy, 0.0, &mut MatMut::col_major(&mut lo[l], d[l], n));
                    }
                }
                // dx overwrites the forward output x once dW has read it.
                None => {
                    let (lo, hi) = self.acts.split_at_mut(l + 1);
                    let dy = Mat::col_major(&hi[0], d[l + 1], n);
                    gemm(1.0, dy, Mat::col_major(&lo[l], d[l], n).t(), 0.0, g);
                    if l > 0 {
                        gemm(1.0, w.t(), dy, 0.0, &mut MatMut::col_major(&mut lo[l], d[l], n));
                    }
                }
            }
        }
    }
}

/// One member's optimiser and buffers in the model trainer's schedule.
struct MemberLane {
    grad: Vec<f32>,
    cache: GaussianCache<f32>,
    adam: Adam<f32>,
    d_mean: Vec<f32>,
    d_logvar: Vec<f32>,
}

/// FLOPs of one forward + backward pass of an MLP (forward, dW and dx GEMMs; no dx at layer 0).
fn train_flops(mlp: &Mlp, n: usize) -> u64 {
    let fwd = 2 * mlp.forward_macs(n);
    let first = 2 * mlp.layers()[0].in_dim * mlp.layers()[0].out_dim * n;
    (3 * fwd - first) as u64
}

fn networks(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(2);
    let mut g = c.benchmark_group("nn");

    // SAC critic: 2×256 ReLU on [s, a] (14 inputs), batch 256, forward + backward + Adam.
    let mlp = Mlp::new(&[14, 256, 256, 1], Activation::Relu, Activation::Identity);
    let mut p = vec![0.0f32; mlp.num_params()];
    mlp.init(&mut p, Init::XavierUniform, None, &mut rng);
    let (x, y) = (uniform(&mut rng, 14 * 256), uniform(&mut rng, 256));
    let (mut cache, mut grad, mut dy) = (MlpCache::default(), vec![0.0; p.len()], vec![0.0; 256]);
    let mut adam = Adam::new(AdamConfig::default(), p.len());
    g.throughput(Throughput::Elements(train_flops(&mlp, 256)));
    g.bench_function("mlp 2x256 relu in14 b256 fwd+bwd", |b| {
        b.iter(|| {
            let out = mlp.forward(&p, &x, 256, &mut cache);
            mse(out, &y, &mut dy);
            mlp.backward(&p, &mut cache, &dy, &mut grad, None);
        })
    });
    g.bench_function("mlp 2x256 relu in14 b256 fwd+bwd+adam", |b| {
        b.iter(|| {
            let out = mlp.forward(&p, &x, 256, &mut cache);
            mse(out, &y, &mut dy);
            mlp.backward(&p, &mut cache, &dy, &mut grad, None);
            adam.step(&mut p, &grad);
        })
    });
    // The same step's GEMMs alone: the rest of the step is the non-GEMM share. Twice: with
    // the dx products overwriting the forward outputs (half the working set of a real step),
    // and on buffers kept as the step keeps them.
    let mut mlp_gemms = GemmSequence::new(&[14, 256, 256, 1], 256, false);
    g.bench_function("mlp 2x256 relu in14 b256 gemms only", |b| b.iter(|| mlp_gemms.run()));
    let mut mlp_gemms_kept = GemmSequence::new(&[14, 256, 256, 1], 256, true);
    g.bench_function("mlp 2x256 relu in14 b256 gemms only, kept buffers", |b| {
        b.iter(|| mlp_gemms_kept.run())
    });

    // Ensemble: 7 members of 4×200 SiLU Gaussian MLPs (23 → 2×18), batch 256 per member.
    let ens = Ensemble::new(GaussianMlp::new(23, &[200, 200, 200, 200], 18, Activation::Silu), 7);
    let mut pe = vec![0.0f32; ens.num_params()];
    ens.init(&mut pe, Init::XavierUniform, &mut rng);
    let xe = uniform(&mut rng, 23 * 256 * 7);
    let te = uniform(&mut rng, 18 * 256 * 7);
    let counts = [256; 7];
    let (mut caches, mut ge) = (Vec::new(), vec![0.0; pe.len()]);
    let (mut dm, mut dl) = (vec![vec![0.0; 18 * 256]; 7], vec![vec![0.0; 18 * 256]; 7]);
    let mut adam_e = Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() }, pe.len());
    g.throughput(Throughput::Elements(7 * train_flops(ens.member().mlp(), 256)));
    // One buffer set per member, as in the step (the same working set, not 7 passes over one).
    let mut member_gemms: Vec<GemmSequence> =
        (0..7).map(|_| GemmSequence::new(&[23, 200, 200, 200, 200, 36], 256, false)).collect();
    g.bench_function("ensemble 7x(4x200 silu) b256 gemms only", |b| {
        b.iter(|| member_gemms.iter_mut().for_each(GemmSequence::run))
    });
    let mut member_gemms_kept: Vec<GemmSequence> =
        (0..7).map(|_| GemmSequence::new(&[23, 200, 200, 200, 200, 36], 256, true)).collect();
    g.bench_function("ensemble 7x(4x200 silu) b256 gemms only, kept buffers", |b| {
        b.iter(|| member_gemms_kept.iter_mut().for_each(GemmSequence::run))
    });
    // The GEMMs of four steps in the model trainer's epoch order (each member its four in a
    // row): the baseline of the member-major step below, like for like.
    g.bench_function("ensemble 7x(4x200 silu) b256 4 steps, member-major, gemms only", |b| {
        b.iter(|| {
            for member in member_gemms_kept.iter_mut() {
                (0..4).for_each(|_| member.run())
            }
        })
    });
    // Adam alone over the 7 members' parameters (its share of the step).
    g.bench_function("ensemble 7x(4x200 silu) adam alone", |b| {
        b.iter(|| adam_e.step(&mut pe, &ge))
    });
    g.bench_function("ensemble 7x(4x200 silu) b256 fwd+bwd+adam", |b| {
        b.iter(|| {
            ens.forward_grouped(&pe, &xe, &counts, &mut caches);
            for m in 0..7 {
                gaussian_nll(
                    &caches[m].mean,
                    &caches[m].logvar,
                    &te[18 * 256 * m..18 * 256 * (m + 1)],
                    &mut dm[m],
                    &mut dl[m],
                );
            }
            ens.backward_grouped(&pe, &mut caches, &dm, &dl, &mut ge);
            adam_e.step(&mut pe, &ge);
        })
    });

    // The same step with every product split by columns and Adam by halves over two threads.
    g.bench_function("ensemble 7x(4x200 silu) b256 fwd+bwd+adam 2 threads", |b| {
        b.iter(|| {
            with_gemm_threads(2, || {
                ens.forward_grouped(&pe, &xe, &counts, &mut caches);
                for m in 0..7 {
                    let t = &te[18 * 256 * m..18 * 256 * (m + 1)];
                    gaussian_nll(&caches[m].mean, &caches[m].logvar, t, &mut dm[m], &mut dl[m]);
                }
                ens.backward_grouped(&pe, &mut caches, &dm, &dl, &mut ge);
                adam_e.step(&mut pe, &ge);
            })
        })
    });

    // The model trainer's order: each member's forward, loss, backward pass and Adam step in
    // turn, on buffers of its own.
    let member = ens.member().clone();
    let per = member.num_params();
    let mut lanes: Vec<MemberLane> = (0..7)
        .map(|_| MemberLane {
            grad: vec![0.0; per],
            cache: GaussianCache::default(),
            adam: Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() }, per),
            d_mean: vec![0.0; 18 * 256],
            d_logvar: vec![0.0; 18 * 256],
        })
        .collect();
    // One member's step: forward, loss, then the backward pass and Adam, separate or fused.
    let member_step = |m: usize, p: &mut [f32], lane: &mut MemberLane, fused: bool| {
        member.forward(p, &xe[23 * 256 * m..23 * 256 * (m + 1)], 256, &mut lane.cache);
        let t = &te[18 * 256 * m..18 * 256 * (m + 1)];
        let (dm, dl) = (&mut lane.d_mean, &mut lane.d_logvar);
        gaussian_nll(&lane.cache.mean, &lane.cache.logvar, t, dm, dl);
        if fused {
            let d = (&dm[..], &dl[..]);
            member.backward_step(p, &mut lane.cache, d, 0.0, &mut lane.grad, &mut lane.adam);
        } else {
            member.backward(p, &mut lane.cache, dm, dl, &mut lane.grad);
            lane.adam.step(p, &lane.grad);
        }
    };
    g.bench_function("ensemble 7x(4x200 silu) b256 member by member", |b| {
        b.iter(|| each_member(false, &mut pe, &mut lanes, |m, p, l| member_step(m, p, l, false)))
    });
    // The same with each member's Adam step inside its backward pass (the model trainer's
    // step): the weight matrices' updates in the stores of their gradient products.
    g.bench_function("ensemble 7x(4x200 silu) b256 member by member, adam fused", |b| {
        b.iter(|| each_member(false, &mut pe, &mut lanes, |m, p, l| member_step(m, p, l, true)))
    });
    // Four minibatches, member-major: each member takes its four steps in a row, so its
    // parameters and moments stay in cache between them (an epoch's order could be either:
    // members are independent). Per step, against four rounds of the member-by-member order.
    g.bench_function("ensemble 7x(4x200 silu) b256 4 steps, minibatch-major", |b| {
        b.iter(|| {
            for _ in 0..4 {
                each_member(false, &mut pe, &mut lanes, |m, p, l| member_step(m, p, l, true))
            }
        })
    });
    g.bench_function("ensemble 7x(4x200 silu) b256 4 steps, member-major", |b| {
        b.iter(|| {
            each_member(false, &mut pe, &mut lanes, |m, p, l| {
                for _ in 0..4 {
                    member_step(m, p, l, true)
                }
            })
        })
    });
    // The model trainer with `model.threads = 2`: its schedule, `each_member`, fused steps.
    g.bench_function("ensemble 7x(4x200 silu) b256 member by member 2 threads", |b| {
        b.iter(|| each_member(true, &mut pe, &mut lanes, |m, p, l| member_step(m, p, l, true)))
    });

    // Ensemble forward of 100 000 inputs split across the 7 members.
    let n_total = 100_000;
    let x_big = uniform(&mut rng, 23 * n_total);
    let split: Vec<usize> = (0..7).map(|b| n_total / 7 + usize::from(b < n_total % 7)).collect();
    g.throughput(Throughput::Elements((2 * ens.member().mlp().forward_macs(n_total)) as u64));
    g.sample_size(20);
    let (mut mean, mut logvar) = (vec![0.0f32; 18 * n_total], vec![0.0f32; 18 * n_total]);
    let (mut scratch, mut raw) = (PredictScratch::default(), Vec::new());
    g.bench_function("ensemble predict 100k split over 7", |b| {
        b.iter(|| {
            ens.predict_grouped(&pe, &x_big, &split, &mut mean, &mut logvar, &mut scratch, &mut raw)
        })
    });
    g.bench_function("ensemble predict 100k split over 7 2 threads", |b| {
        b.iter(|| {
            with_gemm_threads(2, || {
                let (x, m, l) = (&x_big, &mut mean, &mut logvar);
                ens.predict_grouped(&pe, x, &split, m, l, &mut scratch, &mut raw)
            })
        })
    });

    // GRU weight network body: 26 features, 64 hidden, 5 steps, 256 rollouts, fwd + bwd.
    let mut layout = ParamLayout::new();
    let gru = Gru::new(&mut layout, "gru", 0, 26, 64);
    let mut pg = vec![0.0f32; layout.len()];
    gru.init(&mut pg, &mut rng);
    let (xg, dh) = (uniform(&mut rng, 26 * 256 * 5), uniform(&mut rng, 64 * 256 * 5));
    let (mut gcache, mut gg) = (GruCache::default(), vec![0.0; pg.len()]);
    let gru_macs = 5 * 256 * 3 * 64 * (26 + 64);
    g.throughput(Throughput::Elements((3 * 2 * gru_macs) as u64));
    g.sample_size(50);
    g.bench_function("gru 26->64 T5 b256 fwd+bwd", |b| {
        b.iter(|| {
            gru.forward(&pg, &xg, 256, 5, &mut gcache);
            gru.backward(&pg, &mut gcache, &dh, &mut gg, None);
        })
    });
    g.finish();
}

/// FLOPs of one SAC update (targets, critic step, actor step; see `sac_update`).
fn sac_update_flops(nets: &SacNets, n: usize) -> u64 {
    let macs = |m: &Mlp| m.forward_macs(1);
    let first = |m: &Mlp| m.layers()[0].in_dim * m.layers()[0].out_dim;
    let (c, c0, p, p0) =
        (macs(&nets.critic), first(&nets.critic), macs(&nets.policy), first(&nets.policy));
    // Targets: π(s') + 2 Q̄. Critic step: 2 Q forward + 2 backward (dW, dx above layer 0).
    // Actor step: π(s) + 2 Q forward + one input-only backward (each sample through the
    // critic attaining the minimum) + π backward (dW, dx above 0).
    let per_sample = (p + 2 * c) + (2 * c + 2 * (2 * c - c0)) + (p + 2 * c + c + 2 * p - p0);
    (2 * per_sample * n) as u64
}

/// One SAC update of the size of issue 4's goal: Hopper (obs 11, act 3), 2×256, batch 256; and
/// one of mbrl-lib's MBPO size.
fn sac_update(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(3);
    let mut g = c.benchmark_group("sac");
    let config = rewsac_common::config::SacConfig {
        hidden: vec![256, 256],
        lr: 3e-4,
        batch_size: 256,
        gamma: 0.99,
        tau: 0.005,
        init_alpha: 1.0,
        target_entropy_scale: 1.0,
        random_steps: 0,
        updates_per_step: 1,
        squash_epsilon: 1e-6,
        threads: 1,
    };
    let (n, obs, act) = (256, 11, 3);
    let mut sac = Sac::<f32>::new(obs, act, &config, &mut rng);
    let (o, a) = (uniform(&mut rng, obs * n), uniform(&mut rng, act * n));
    let (r, o2) = (uniform(&mut rng, n), uniform(&mut rng, obs * n));
    let d = vec![0.0f32; n];
    let batch = SacBatch { n, obs: &o, actions: &a, rewards: &r, next_obs: &o2, terminated: &d };
    g.throughput(Throughput::Elements(sac_update_flops(&sac.nets, n)));
    g.bench_function("update obs11 act3 2x256 b256", |b| {
        b.iter(|| sac.update(&batch, None, &mut rng))
    });
    // Two threads (needs a second free core): the twin critics at once, the policy's
    // products split by columns.
    let two = rewsac_common::config::SacConfig { threads: 2, ..config };
    let mut sac2 = Sac::<f32>::new(obs, act, &two, &mut rng);
    g.bench_function("update obs11 act3 2x256 b256 2 threads", |b| {
        b.iter(|| sac2.update(&batch, None, &mut rng))
    });
    // Only the products split (the critics one after the other), for comparison.
    g.bench_function("update obs11 act3 2x256 b256 2 gemm threads", |b| {
        b.iter(|| with_gemm_threads(2, || sac.update(&batch, None, &mut rng)))
    });

    // The SAC of mbrl-lib's MBPO HalfCheetah defaults (`deploy/configs/mbrl-lib-halfcheetah.toml`):
    // obs 17, act 6, 2×512, where the products are large enough for any BLAS to run well.
    let (obs, act) = (17, 6);
    let wide = rewsac_common::config::SacConfig { hidden: vec![512, 512], ..config };
    let mut sac = Sac::<f32>::new(obs, act, &wide, &mut rng);
    let (o, a) = (uniform(&mut rng, obs * n), uniform(&mut rng, act * n));
    let o2 = uniform(&mut rng, obs * n);
    let batch = SacBatch { n, obs: &o, actions: &a, rewards: &r, next_obs: &o2, terminated: &d };
    g.throughput(Throughput::Elements(sac_update_flops(&sac.nets, n)));
    g.bench_function("update obs17 act6 2x512 b256", |b| {
        b.iter(|| sac.update(&batch, None, &mut rng))
    });
    g.finish();
}

criterion_group!(benches, peak, gemm_shapes, networks, sac_update);
criterion_main!(benches);
