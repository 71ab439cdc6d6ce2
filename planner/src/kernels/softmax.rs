//! Log-softmax of the output head's rows, and the attention's masked softmax, without
//! candle: the largest value, a sum of exponentials by a polynomial (AVX-512 where the
//! CPU has it: libm's `expf` one value at a time was 7% of a step), and each row written
//! once. The
//! vector and plain code run the same operations in the same order (16 lanes, then the
//! lanes summed in a fixed order), so an integer kernel's scores do not depend on which
//! of the two ran.

pub(super) const LANES: usize = 16;

/// `e^x` for `x ≤ 0` (0 below −87, and for −∞: a masked position) to a few ulp:
/// `x = n·ln 2 + r`, a degree-6 polynomial in `r`, times `2^n`.
pub(super) fn exp(x: f32) -> f32 {
    if x < -87.0 {
        return 0.0;
    }
    let n = (x * std::f32::consts::LOG2_E).round_ties_even();
    let r = n.mul_add(-LN2_HI, x);
    let r = n.mul_add(-LN2_LO, r);
    let mut p = C[0];
    for c in &C[1..] {
        p = p.mul_add(r, *c);
    }
    p * f32::from_bits(((n as i32 + 127) << 23) as u32)
}

pub(super) const LN2_HI: f32 = 0.693_145_75;
pub(super) const LN2_LO: f32 = 1.428_606_8e-6;
/// Taylor coefficients of `e^r`, highest first.
pub(super) const C: [f32; 7] = [
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
    1.0,
    1.0,
];

/// The sum of 16 lanes in a fixed order (pairs, then pairs of pairs).
pub(super) fn lanes_sum(mut l: [f32; LANES]) -> f32 {
    let mut w = LANES;
    while w > 1 {
        w /= 2;
        for i in 0..w {
            l[i] += l[i + w];
        }
    }
    l[0]
}

/// `log Σ e^x` of one row, in plain Rust.
pub(super) fn lse(row: &[f32]) -> f32 {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut acc = [0f32; LANES];
    let chunks = row.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += exp(v - max);
        }
    }
    let mut s = lanes_sum(acc);
    for &v in tail {
        s += exp(v - max);
    }
    max + s.ln()
}

/// The attention's softmax in place: each `t`-long row of `x` plus its row of `mask`
/// (row `r` takes `mask` row `r % (mask.len() / t)`: the query heads stacked over one
/// mask), vector code where `simd` and the CPU has AVX-512F.
pub fn masked_softmax(x: &mut [f32], mask: &[f32], t: usize, simd: bool) {
    let simd = simd && super::has_avx512f();
    let rows = mask.len() / t.max(1);
    for (r, row) in x.chunks_exact_mut(t.max(1)).enumerate() {
        softmax_row(row, &mask[(r % rows.max(1)) * t..][..t], simd);
    }
}

/// One row of [`masked_softmax`]; `simd` only where the CPU has AVX-512F.
pub(super) fn softmax_row(row: &mut [f32], mask: &[f32], simd: bool) {
    for (v, k) in row.iter_mut().zip(mask) {
        *v += k;
    }
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    // SAFETY: the caller checked that the CPU has AVX-512F.
    let sum = if simd {
        unsafe { simd::exp_sum_avx512(row, max) }
    } else {
        exp_sum(row, max)
    };
    let inv = 1.0 / sum;
    for v in row.iter_mut() {
        *v *= inv;
    }
}

/// `row = e^(row − max)` in place; returns the sum (16 lanes, then the tail).
pub(super) fn exp_sum(row: &mut [f32], max: f32) -> f32 {
    let mut acc = [0f32; LANES];
    let mut chunks = row.chunks_exact_mut(LANES);
    for c in &mut chunks {
        for (a, v) in acc.iter_mut().zip(c.iter_mut()) {
            *v = exp(*v - max);
            *a += *v;
        }
    }
    let mut s = lanes_sum(acc);
    for v in chunks.into_remainder() {
        *v = exp(*v - max);
        s += *v;
    }
    s
}

/// The log-softmax of each `vocab`-long row of `logits`, vector code where `simd` and the
/// CPU has AVX-512F.
pub fn log_softmax_rows(logits: &[f32], vocab: usize, simd: bool) -> Vec<Vec<f32>> {
    let simd = simd && super::has_avx512f();
    logits
        .chunks_exact(vocab.max(1))
        .map(|row| {
            // SAFETY: the CPU has AVX-512F (checked above).
            let l = if simd {
                unsafe { simd::lse_avx512(row) }
            } else {
                lse(row)
            };
            row.iter().map(|v| v - l).collect()
        })
        .collect()
}

/// The vector code (x86-64 with AVX-512F, checked by the callers).
#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
pub(super) mod simd {
    use std::arch::x86_64::*;

    use super::{exp, lanes_sum, C, LANES, LN2_HI, LN2_LO};

    /// [`exp`] of 16 lanes, the same operations.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(in crate::kernels) unsafe fn exp16(x: __m512) -> __m512 {
        let floor = _mm512_set1_ps(-87.0);
        let keep = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(x, floor);
        let x = _mm512_max_ps(x, floor);
        let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::LOG2_E)),
        );
        let r = _mm512_fmadd_ps(n, _mm512_set1_ps(-LN2_HI), x);
        let r = _mm512_fmadd_ps(n, _mm512_set1_ps(-LN2_LO), r);
        let mut p = _mm512_set1_ps(C[0]);
        for c in &C[1..] {
            p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(*c));
        }
        let two_n = _mm512_castsi512_ps(_mm512_slli_epi32::<23>(_mm512_add_epi32(
            _mm512_cvtps_epi32(n),
            _mm512_set1_epi32(127),
        )));
        _mm512_maskz_mov_ps(keep, _mm512_mul_ps(p, two_n))
    }

    /// The same as [`lse`] with AVX-512.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(in crate::kernels) unsafe fn lse_avx512(row: &[f32]) -> f32 {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let vmax = _mm512_set1_ps(max);
        let mut acc = _mm512_setzero_ps();
        let chunks = row.chunks_exact(LANES);
        let tail = chunks.remainder();
        for c in chunks {
            acc = _mm512_add_ps(acc, exp16(_mm512_sub_ps(_mm512_loadu_ps(c.as_ptr()), vmax)));
        }
        let mut l = [0f32; LANES];
        _mm512_storeu_ps(l.as_mut_ptr(), acc);
        let mut s = lanes_sum(l);
        for &v in tail {
            s += exp(v - max);
        }
        max + s.ln()
    }

    /// [`exp_sum`] with AVX-512.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(in crate::kernels) unsafe fn exp_sum_avx512(row: &mut [f32], max: f32) -> f32 {
        let vmax = _mm512_set1_ps(max);
        let mut acc = _mm512_setzero_ps();
        let mut chunks = row.chunks_exact_mut(LANES);
        for c in &mut chunks {
            let e = exp16(_mm512_sub_ps(_mm512_loadu_ps(c.as_ptr()), vmax));
            _mm512_storeu_ps(c.as_mut_ptr(), e);
            acc = _mm512_add_ps(acc, e);
        }
        let mut l = [0f32; LANES];
        _mm512_storeu_ps(l.as_mut_ptr(), acc);
        let mut s = lanes_sum(l);
        for v in chunks.into_remainder() {
            *v = exp(*v - max);
            s += *v;
        }
        s
    }
}

/// Other targets: the plain code (never reached: [`super::has_avx512f`] is false there).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
pub(super) mod simd {
    /// [`super::lse`].
    pub(in crate::kernels) unsafe fn lse_avx512(row: &[f32]) -> f32 {
        super::lse(row)
    }
    /// [`super::exp_sum`].
    pub(in crate::kernels) unsafe fn exp_sum_avx512(row: &mut [f32], max: f32) -> f32 {
        super::exp_sum(row, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_polynomial_exp_is_libms_within_eight_ulp() {
        for i in 0..=1740 {
            let x = -(i as f32) * 0.05;
            let (a, b) = (exp(x), x.exp());
            assert!((a - b).abs() <= 8.0 * f32::EPSILON * b, "{x}: {a} vs {b}");
        }
        // Below −87 (and a masked −∞) it is 0, never NaN.
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(-87.5), 0.0);
        assert!(exp(-87.0) > 0.0);
    }

    #[test]
    fn the_masked_softmax_gives_masked_places_nothing_and_the_vector_code_matches() {
        let t = 37;
        let mask: Vec<f32> = (0..2 * t)
            .map(|i| if i % 5 == 0 { f32::NEG_INFINITY } else { 0.0 })
            .collect();
        let x: Vec<f32> = (0..6 * t)
            .map(|i| ((i * 29 % 41) as f32 - 20.0) * 0.7)
            .collect();
        let mut plain = x.clone();
        masked_softmax(&mut plain, &mask, t, false);
        for (r, row) in plain.chunks_exact(t).enumerate() {
            let total: f32 = row.iter().sum();
            assert!((total - 1.0).abs() < 1e-5, "{total}");
            for (i, v) in row.iter().enumerate() {
                assert_eq!(*v == 0.0, mask[(r % 2) * t + i] == f32::NEG_INFINITY);
            }
        }
        if crate::kernels::has_avx512f() {
            let mut fast = x;
            masked_softmax(&mut fast, &mask, t, true);
            assert_eq!(plain, fast);
        }
    }

    #[test]
    fn rows_sum_to_one_and_the_vector_code_matches_the_plain_bit_for_bit() {
        let vocab = 1000 + 7;
        let logits: Vec<f32> = (0..3 * vocab)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.3)
            .collect();
        let plain = log_softmax_rows(&logits, vocab, false);
        for row in &plain {
            let total: f64 = row.iter().map(|&v| (v as f64).exp()).sum();
            assert!((total - 1.0).abs() < 1e-5, "{total}");
        }
        if crate::kernels::has_avx512f() {
            assert_eq!(plain, log_softmax_rows(&logits, vocab, true));
        }
    }
}
