//! NumPy's summation order, so rewards match Gymnasium's to the last bit.
//!
//! `np.sum` on a contiguous float64 array starts from the identity 0.0 and adds the result of
//! NumPy's pairwise summation (`DOUBLE_pairwise_sum` in `loops_utils.h`): fewer than 8 values are
//! added in order; up to 128 values go into 8 interleaved accumulators combined as
//! `((r0+r1)+(r2+r3))+((r4+r5)+(r6+r7))` plus the tail in order; longer arrays are split in two
//! halves (the first a multiple of 8 long) and summed recursively. Floating-point addition is not
//! associative, so any other order differs in the last bits (8 actions of Ant already do).

/// Block size below which NumPy stops splitting (`PW_BLOCKSIZE`).
const BLOCK: usize = 128;

/// `np.sum(values)` for a contiguous float64 array, bit for bit.
pub fn sum(values: &[f64]) -> f64 {
    0.0 + pairwise(values.len(), &|i| values[i], 0)
}

/// `np.sum(np.square(values))`, bit for bit, without an intermediate array.
pub fn sum_of_squares(values: &[f64]) -> f64 {
    0.0 + pairwise(values.len(), &|i| values[i] * values[i], 0)
}

/// `np.sum(np.square(np.clip(values, low, high)))`, bit for bit.
pub fn sum_of_clipped_squares(values: &[f64], low: f64, high: f64) -> f64 {
    let clipped = |i: usize| {
        let v = clip(values[i], low, high);
        v * v
    };
    0.0 + pairwise(values.len(), &clipped, 0)
}

/// `np.clip(value, low, high)` for one float (NaN passes through, as in NumPy).
pub fn clip(value: f64, low: f64, high: f64) -> f64 {
    if value.is_nan() { value } else { value.max(low).min(high) }
}

fn pairwise<F: Fn(usize) -> f64>(n: usize, value: &F, start: usize) -> f64 {
    if n < 8 {
        let mut res = -0.0;
        for i in 0..n {
            res += value(start + i);
        }
        res
    } else if n <= BLOCK {
        let mut r = [0.0; 8];
        for (k, r) in r.iter_mut().enumerate() {
            *r = value(start + k);
        }
        let mut i = 8;
        while i < n - n % 8 {
            for (k, r) in r.iter_mut().enumerate() {
                *r += value(start + i + k);
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += value(start + i);
            i += 1;
        }
        res
    } else {
        let half = n / 2;
        let half = half - half % 8;
        pairwise(half, value, start) + pairwise(n - half, value, start + half)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_arrays_add_in_order() {
        let v = [1e16, 1.0, -1e16, 1.0];
        assert_eq!(sum(&v), ((1e16 + 1.0) + -1e16) + 1.0);
    }

    #[test]
    fn eight_values_use_the_pairwise_tree_not_the_running_sum() {
        // In order: 1e16 + 1 + 1 + ... is absorbed; the tree adds (1+1) pairs first.
        let v = [1e16, 1.0, 1.0, 1.0, -1e16, 1.0, 1.0, 1.0];
        let tree = ((1e16 + 1.0) + (1.0 + 1.0)) + ((-1e16 + 1.0) + (1.0 + 1.0));
        let running = v.iter().fold(0.0, |acc, x| acc + x);
        assert_eq!(sum(&v), tree);
        assert_ne!(tree, running, "the example must tell the two orders apart");
    }

    #[test]
    fn long_arrays_split_at_a_multiple_of_eight() {
        let v: Vec<f64> = (0..300).map(|i| ((i * 7919) % 1000) as f64 * 1.37e-3).collect();
        let expect = 0.0 + pairwise(144, &|i| v[i], 0) + pairwise(156, &|i| v[144 + i], 0);
        assert_eq!(sum(&v), expect);
        assert!((sum(&v) - v.iter().sum::<f64>()).abs() < 1e-9);
    }

    #[test]
    fn squares_and_clipping_match_their_definitions() {
        let v = [0.5, -2.0, 3.0, 0.25, -0.75, 1.5, -1.0, 2.5, 0.1];
        let sq: Vec<f64> = v.iter().map(|x| x * x).collect();
        assert_eq!(sum_of_squares(&v), sum(&sq));
        let cl: Vec<f64> = v.iter().map(|x| clip(*x, -1.0, 1.0).powi(2)).collect();
        assert_eq!(sum_of_clipped_squares(&v, -1.0, 1.0), sum(&cl));
        assert!(clip(f64::NAN, -1.0, 1.0).is_nan());
    }
}
