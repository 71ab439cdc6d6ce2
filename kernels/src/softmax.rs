//! Log-softmax of the output head's rows without candle: the largest value, a sum of
//! exponentials by a polynomial (AVX-512 where the CPU has it: libm's `expf` one value
//! at a time was 7% of a step), and each row written once; the polynomial and the
//! fixed-order lane sum are shared with the attention's softmax ([`super::attention`]).
//! The vector and plain code run the same operations in the same order (16 lanes, then
//! the lanes summed in a fixed order), so an integer kernel's scores do not depend on
//! which of the two ran.

use super::Lanes;

pub(super) const LANES: usize = 16;

/// `e^x` for `x ≤ 0` (0 below −87, and for −∞: a masked position) to a few ulp:
/// `x = n·ln 2 + r`, a degree-6 polynomial in `r`, times `2^n`.
#[inline(always)]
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
#[inline(always)]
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
#[inline(always)]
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

/// The log-softmax of each `vocab`-long row of `logits`: AVX-512 code where `lanes` asks
/// for it and the CPU has AVX-512F, the plain code compiled for AVX2 and FMA for
/// [`Lanes::Avx2`] (the caller checked the CPU), else as built.
pub fn log_softmax_rows(logits: &[f32], vocab: usize, lanes: Lanes) -> Vec<Vec<f32>> {
    let lanes = match lanes {
        Lanes::Avx512 if super::has_avx512f() => Lanes::Avx512,
        Lanes::Avx2 => Lanes::Avx2,
        _ => Lanes::Plain,
    };
    logits
        .chunks_exact(vocab.max(1))
        .map(|row| {
            // SAFETY: the CPU has AVX-512F (checked above) or AVX2 and FMA (the caller's).
            let l = match lanes {
                Lanes::Avx512 => unsafe { simd::lse_avx512(row) },
                Lanes::Avx2 => unsafe { simd::lse_avx2(row) },
                Lanes::Plain => lse(row),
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

    /// [`super::lse`] compiled for AVX2 and FMA (the same operations).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn lse_avx2(row: &[f32]) -> f32 {
        super::lse(row)
    }

    /// [`exp`] of 16 lanes, the same operations.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) unsafe fn exp16(x: __m512) -> __m512 {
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
    pub(crate) unsafe fn lse_avx512(row: &[f32]) -> f32 {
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
}

/// Other targets: the plain code (never reached: [`super::has_avx512f`] is false there).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
pub(super) mod simd {
    pub(crate) use lse_avx512 as lse_avx2;

    /// [`super::lse`].
    pub(crate) unsafe fn lse_avx512(row: &[f32]) -> f32 {
        super::lse(row)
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
    fn rows_sum_to_one_and_the_vector_code_matches_the_plain_bit_for_bit() {
        let vocab = 1000 + 7;
        let logits: Vec<f32> = (0..3 * vocab)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.3)
            .collect();
        let plain = log_softmax_rows(&logits, vocab, Lanes::Plain);
        for row in &plain {
            let total: f64 = row.iter().map(|&v| (v as f64).exp()).sum();
            assert!((total - 1.0).abs() < 1e-5, "{total}");
        }
        if crate::has_avx512f() {
            assert_eq!(plain, log_softmax_rows(&logits, vocab, Lanes::Avx512));
        }
        if crate::Kernel::Avx2.available() {
            assert_eq!(plain, log_softmax_rows(&logits, vocab, Lanes::Avx2));
        }
    }
}
