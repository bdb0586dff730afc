use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use crate::nn::{Activation, Mat, MatMut, Scalar, gemm};

fn check<T: Scalar>(
    m: usize,
    k: usize,
    n: usize,
    transpose_a: bool,
    transpose_b: bool,
    beta: f64,
    rng: &mut StdRng,
) {
    let a: Vec<T> = (0..m * k).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
    let b: Vec<T> = (0..k * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
    let c0: Vec<T> = (0..m * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
    let am = if transpose_a { Mat::col_major(&a, k, m).t() } else { Mat::col_major(&a, m, k) };
    let bm = if transpose_b { Mat::col_major(&b, n, k).t() } else { Mat::col_major(&b, k, n) };
    let mut c = c0.clone();
    gemm(T::of(0.75), am, bm, T::of(beta), &mut MatMut::col_major(&mut c, m, n));
    let tol = if T::BYTES == 4 { 1e-5 } else { 1e-13 } * (k as f64).max(1.0);
    for j in 0..n {
        for i in 0..m {
            let dot: f64 = (0..k).map(|p| am.at(i, p).f64() * bm.at(p, j).f64()).sum();
            let expected = 0.75 * dot + beta * c0[i + j * m].f64();
            let got = c[i + j * m].f64();
            assert!(
                (got - expected).abs() <= tol,
                "{m}x{k}x{n} tA={transpose_a} tB={transpose_b} β={beta} at ({i},{j}): {got} vs {expected}"
            );
        }
    }
}

#[test]
fn blocked_gemm_matches_the_definition_on_edge_shapes() {
    let mut rng = StdRng::seed_from_u64(1);
    let sizes = [1, 3, 12, 13, 31, 32, 33, 65];
    for &m in &sizes {
        for &n in &sizes {
            for &k in &[1, 7, 33] {
                let (ta, tb) = ((m + n) % 2 == 0, (m + k) % 3 == 0);
                check::<f32>(m, k, n, ta, tb, [0.0, 1.0, 0.5][(m + n + k) % 3], &mut rng);
                check::<f64>(m, k, n, tb, ta, [0.0, 1.0, 0.5][(m * n + k) % 3], &mut rng);
            }
        }
    }
}

#[test]
fn bias_is_added_once_per_row() {
    use crate::nn::gemm_bias;
    let mut rng = StdRng::seed_from_u64(3);
    for &(m, k, n) in &[(1, 1, 1), (13, 5, 7), (33, 300, 14), (200, 0, 3), (45, 17, 29)] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let bias: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut c = vec![f32::NAN; m * n];
        let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
        gemm_bias(am, bm, &bias, &mut MatMut::col_major(&mut c, m, n));
        for j in 0..n {
            for i in 0..m {
                let dot: f64 = (0..k).map(|p| am.at(i, p) as f64 * bm.at(p, j) as f64).sum();
                let expected = dot + bias[i] as f64;
                assert!(
                    (c[i + j * m] as f64 - expected).abs() < 1e-5 * (k as f64 + 1.0),
                    "{m}x{k}x{n} ({i},{j})"
                );
            }
        }
    }
}

#[test]
fn blocked_gemm_crosses_every_block_boundary() {
    // k > KC, m > MC, and n > NC exercise the slab, block and panel loops together.
    let mut rng = StdRng::seed_from_u64(2);
    check::<f32>(200, 300, 40, false, true, 1.0, &mut rng);
    check::<f32>(40, 520, 3100, true, false, 0.0, &mut rng);
    check::<f64>(197, 261, 29, true, true, 0.5, &mut rng);
}

/// The fused activation and derivative equal the product followed by the slice kernels,
/// on full tiles, edge tiles and a depth of two slabs (where only the last may activate).
fn fused_matches_unfused<T: Scalar>(rng: &mut StdRng, tol: f64) {
    use crate::nn::scalar::{Fused, product};
    let all = [
        Activation::Identity,
        Activation::Relu,
        Activation::Silu,
        Activation::Tanh,
        Activation::Sigmoid,
    ];
    for &(m, k, n) in &[(64, 40, 24), (45, 17, 29), (33, 300, 14), (7, 1, 3)] {
        let a: Vec<T> = (0..m * k).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let b: Vec<T> = (0..k * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let bias: Vec<T> = (0..m).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let d: Vec<T> = (0..m * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
        let mut z = vec![T::zero(); m * n];
        crate::nn::gemm_bias(am, bm, &bias, &mut MatMut::col_major(&mut z, m, n));
        let close = |got: &[T], want: &[T], what: &str| {
            for (i, (g, w)) in got.iter().zip(want).enumerate() {
                let (g, w) = (g.f64(), w.f64());
                assert!(
                    (g - w).abs() <= tol * (1.0 + w.abs()),
                    "{what} {m}x{k}x{n} [{i}]: {g} vs {w}"
                );
            }
        };
        for f in all {
            let mut y_want = vec![T::zero(); m * n];
            f.forward(&z, &mut y_want);
            let s_want: Vec<T> = z.iter().map(|&z| f.value_and_slope(z).1).collect();
            let (mut y_got, mut s_got) = (vec![T::zero(); m * n], vec![T::zero(); m * n]);
            let mut c = MatMut::col_major(&mut y_got, m, n);
            product(
                T::one(),
                am,
                bm,
                T::zero(),
                Some(&bias),
                Fused::WithSlope(f, &mut s_got),
                &mut c,
            );
            close(&y_got, &y_want, &format!("{f:?} with slope: y"));
            close(&s_got, &s_want, &format!("{f:?} with slope: s"));
            let mut applied = vec![T::zero(); m * n];
            let mut c = MatMut::col_major(&mut applied, m, n);
            product(T::one(), am, bm, T::zero(), Some(&bias), Fused::Apply(f), &mut c);
            close(&applied, &y_want, &format!("{f:?} apply"));
            // The derivative: with `d` as the product, c = d · f'(z).
            let eye: Vec<T> =
                (0..m * m).map(|i| if i % (m + 1) == 0 { T::one() } else { T::zero() }).collect();
            let mut want = d.clone();
            f.backward(&y_want, &s_want, &mut want);
            let mut got = vec![T::zero(); m * n];
            let (em, dm) = (Mat::col_major(&eye, m, m), Mat::col_major(&d, m, n));
            let mut c = MatMut::col_major(&mut got, m, n);
            let fused = Fused::Slope(f, &y_want, &s_want);
            product(T::one(), em, dm, T::zero(), None, fused, &mut c);
            close(&got, &want, &format!("{f:?} slope"));
        }
    }
}

#[test]
fn fused_activations_match_the_separate_passes() {
    let mut rng = StdRng::seed_from_u64(4);
    fused_matches_unfused::<f32>(&mut rng, 2e-6);
    fused_matches_unfused::<f64>(&mut rng, 0.0);
}

/// The f32 arithmetic every vector kernel must give bit for bit, whatever its tile: per
/// element one FMA chain over each slab's depth from zero, stored as
/// `fma(sum, α, fma(β, C, bias))`. A machine with another kernel then computes the same
/// products, ReLU layers and Adam steps (the SiLU, tanh and sigmoid epilogues differ in
/// their reciprocal and are checked to a tolerance above).
struct FmaReference;

impl super::MicroKernel<f32> for FmaReference {
    const MR: usize = 8;
    const NR: usize = 4;
    unsafe fn run(
        kc: usize,
        alpha: f32,
        a: *const f32,
        b: *const f32,
        out: super::Epilogue<f32>,
        c: *mut f32,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        use super::Pointwise;
        for j in 0..cols {
            for i in 0..rows {
                // SAFETY: i < rows, j < cols and p < kc stay inside the panels and tile.
                unsafe {
                    let mut sum = 0.0f32;
                    for p in 0..kc {
                        sum = (*a.add(p * 8 + i)).mul_add(*b.add(p * 4 + j), sum);
                    }
                    let at = i + j * csc;
                    let bias = if out.bias.is_null() { 0.0 } else { *out.bias.add(i) };
                    let with_c =
                        if out.beta == 0.0 { bias } else { out.beta.mul_add(*c.add(at), bias) };
                    let x = sum.mul_add(alpha, with_c);
                    let relu = |x: f32| if x > 0.0 { x } else { 0.0 };
                    let value = match out.pointwise {
                        Pointwise::None | Pointwise::Apply(Activation::Identity) => x,
                        Pointwise::Apply(Activation::Relu) => relu(x),
                        Pointwise::Slope(Activation::Relu, y, _) => {
                            if *y.add(at) > 0.0 {
                                x
                            } else {
                                0.0
                            }
                        }
                        Pointwise::Adam(t) => {
                            let (p, m, v) = (t.p.add(at), t.m.add(at), t.v.add(at));
                            (*t.step).apply(&mut *p, x, &mut *m, &mut *v);
                            continue;
                        }
                        _ => unreachable!("not a bit-exact epilogue"),
                    };
                    *c.add(at) = value;
                }
            }
        }
    }
}

#[test]
fn f32_kernels_are_one_fma_chain_per_element() {
    use super::{AdamTile, Epilogue, Job, Operand, PackBuffers, Pointwise, blocked, gemm_f32};
    use crate::nn::optim::AdamStep;
    if super::F32Kernel::detect() == super::F32Kernel::Portable {
        // The portable kernel multiplies and adds: another rounding, by design.
        eprintln!("no vector f32 kernel on this CPU: nothing to check");
        return;
    }
    let mut rng = StdRng::seed_from_u64(6);
    let step = AdamStep {
        beta: (0.9, 0.999),
        one_minus_beta: (0.1, 0.001),
        step_size: 3e-4,
        inv_bias2_sqrt: 7.0,
        eps: 1e-8,
        l2: 1e-4,
        decoupled: 0.0,
    };
    let shapes = [(256, 256, 256), (33, 300, 14), (45, 17, 29), (7, 1, 3), (40, 520, 70)];
    for (case, &(m, k, n)) in shapes.iter().enumerate() {
        let mut v =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (a, b, c0, bias, y, p0, m0) =
            (v(m * k), v(k * n), v(m * n), v(m), v(m * n), v(m * n), v(m * n));
        let v0: Vec<f32> = v(m * n).iter().map(|x| x * x).collect();
        for variant in 0..8 {
            let (ta, tb) = (variant % 2 == 1, (variant / 2) % 2 == 1);
            let beta = [0.0, 1.0, 0.5][(variant + case) % 3];
            let ao = if ta {
                Operand { ptr: a.as_ptr(), rs: k as isize, cs: 1 }
            } else {
                Operand { ptr: a.as_ptr(), rs: 1, cs: m as isize }
            };
            let bo = if tb {
                Operand { ptr: b.as_ptr(), rs: n as isize, cs: 1 }
            } else {
                Operand { ptr: b.as_ptr(), rs: 1, cs: k as isize }
            };
            let run = |vector: bool| {
                let (mut c, mut p, mut mo, mut vo) =
                    (c0.clone(), p0.clone(), m0.clone(), v0.clone());
                let pointwise = match variant / 4 {
                    _ if case == 0 && variant == 7 => Pointwise::Adam(AdamTile {
                        p: p.as_mut_ptr(),
                        m: mo.as_mut_ptr(),
                        v: vo.as_mut_ptr(),
                        step: &step,
                    }),
                    0 => Pointwise::Apply(Activation::Relu),
                    _ if beta == 0.0 => Pointwise::Slope(Activation::Relu, y.as_ptr(), y.as_ptr()),
                    _ => Pointwise::None,
                };
                let bias = if variant % 3 == 0 { std::ptr::null() } else { bias.as_ptr() };
                let out = Epilogue { beta, bias, pointwise };
                let c_ptr = c.as_mut_ptr();
                // SAFETY: the operands hold m·k, k·n and m·n values in the layouts given.
                unsafe {
                    if vector {
                        gemm_f32(m, k, n, 0.75, ao, bo, out, c_ptr, m);
                    } else {
                        let job = Job { m, k, n, alpha: 0.75, a: ao, b: bo, out, c: c_ptr, csc: m };
                        blocked::<f32, FmaReference>(job, &mut PackBuffers::new());
                    }
                }
                let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
                (bits(&c), bits(&p), bits(&mo), bits(&vo))
            };
            assert!(run(true) == run(false), "{m}x{k}x{n}, variant {variant}: not bit-exact");
        }
    }
}

#[test]
fn two_threads_give_bit_identical_products() {
    use crate::nn::with_gemm_threads;
    let mut rng = StdRng::seed_from_u64(5);
    for &(m, k, n) in &[(256, 256, 256), (200, 37, 301), (64, 300, 25)] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let bias: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let run = |threads| {
            let (mut y, mut s) = (vec![0.0f32; m * n], vec![0.0f32; m * n]);
            with_gemm_threads(threads, || {
                let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
                let silu = crate::nn::Activation::Silu;
                let fused = crate::nn::scalar::Fused::WithSlope(silu, &mut s);
                let mut c = MatMut::col_major(&mut y, m, n);
                crate::nn::scalar::product(1.0, am, bm, 0.0, Some(&bias), fused, &mut c);
            });
            (y, s)
        };
        assert_eq!(run(2), run(1), "{m}x{k}x{n}");
    }
}
