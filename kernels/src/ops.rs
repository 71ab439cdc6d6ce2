//! The elementwise parts of a layer for the integer kernels' forward, on plain vectors
//! (candle's ops cost a pool wake-up and a fresh tensor each): RMS norm, and the gated
//! unit `silu(g) · u` with the polynomial exponential (AVX-512 where asked and the CPU
//! has it, the same operations as the plain code, bit for bit).

use super::softmax::exp;
use super::Lanes;

/// Each `w.len()`-long row of `x` divided by its root mean square (plus `eps`), times `w`.
pub fn rms_norm(x: &[f32], w: &[f32], eps: f32) -> Vec<f32> {
    let d = w.len().max(1);
    let mut out = Vec::with_capacity(x.len());
    for row in x.chunks_exact(d) {
        let ms = row.iter().map(|v| v * v).sum::<f32>() / d as f32;
        let inv = 1.0 / (ms + eps).sqrt();
        out.extend(row.iter().zip(w).map(|(v, g)| v * inv * g));
    }
    out
}

/// `x += y`.
pub fn add_into(x: &mut [f32], y: &[f32]) {
    for (a, b) in x.iter_mut().zip(y) {
        *a += b;
    }
}

/// `silu(g) · u` for rows `[g | u]` of `2·ffn`: `(rows, ffn)`; AVX-512 code where `lanes`
/// asks for it and the CPU has AVX-512F, the plain code compiled for AVX2 and FMA for
/// [`Lanes::Avx2`] (the caller checked the CPU), else as built.
pub fn silu_mul(gu: &[f32], ffn: usize, lanes: Lanes) -> Vec<f32> {
    let mut out = vec![0f32; gu.len() / 2];
    for (row, o) in gu.chunks_exact(2 * ffn).zip(out.chunks_exact_mut(ffn)) {
        let (g, u) = row.split_at(ffn);
        match lanes {
            Lanes::Avx512 if super::has_avx512f() => {
                // SAFETY: the CPU has AVX-512F (checked just now).
                let done = unsafe { simd::silu_mul_avx512(g, u, o) };
                plain_row(&g[done..], &u[done..], &mut o[done..]);
            }
            // SAFETY: the caller checked AVX2 and FMA.
            Lanes::Avx2 => unsafe { simd::plain_row_avx2(g, u, o) },
            _ => plain_row(g, u, o),
        }
    }
    out
}

/// One row's `silu(g) · u` in plain Rust.
#[inline(always)]
fn plain_row(g: &[f32], u: &[f32], o: &mut [f32]) {
    for ((o, &g), &u) in o.iter_mut().zip(g).zip(u) {
        *o = silu(g) * u;
    }
}

/// `g · sigmoid(g)`, the exponential of `−|g|` only (no overflow).
#[inline(always)]
fn silu(g: f32) -> f32 {
    let e = exp(-g.abs());
    let den = 1.0 + e;
    let s = if g >= 0.0 { 1.0 / den } else { e / den };
    g * s
}

/// The vector code (x86-64 with AVX-512F, checked by the callers).
#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
mod simd {
    use std::arch::x86_64::*;

    use super::super::softmax::simd::exp16;

    /// [`super::plain_row`] compiled for AVX2 and FMA (the same operations).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn plain_row_avx2(g: &[f32], u: &[f32], o: &mut [f32]) {
        super::plain_row(g, u, o)
    }

    /// [`silu_mul`]'s row in 16 lanes; returns how many it did.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn silu_mul_avx512(g: &[f32], u: &[f32], o: &mut [f32]) -> usize {
        let n = g.len() / 16 * 16;
        let (one, sign) = (_mm512_set1_ps(1.0), _mm512_set1_ps(-0.0));
        for i in (0..n).step_by(16) {
            let gv = _mm512_loadu_ps(g.as_ptr().add(i));
            let neg_abs = _mm512_or_ps(gv, sign);
            let e = exp16(neg_abs);
            let den = _mm512_add_ps(one, e);
            let pos = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(gv, _mm512_setzero_ps());
            // One division: the numerator chosen first (`1` where g ≥ 0, else `e`).
            let s = _mm512_div_ps(_mm512_mask_blend_ps(pos, e, one), den);
            let y = _mm512_mul_ps(_mm512_mul_ps(gv, s), _mm512_loadu_ps(u.as_ptr().add(i)));
            _mm512_storeu_ps(o.as_mut_ptr().add(i), y);
        }
        n
    }
}

/// Other targets: nothing done in lanes (never reached: [`super::has_avx512f`] is false).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
mod simd {
    /// [`super::plain_row`] (never reached: `Lanes::Avx2` is only asked for on x86-64).
    pub(super) unsafe fn plain_row_avx2(g: &[f32], u: &[f32], o: &mut [f32]) {
        super::plain_row(g, u, o)
    }

    /// Does nothing; the plain loop does every column.
    pub(super) unsafe fn silu_mul_avx512(_: &[f32], _: &[f32], _: &mut [f32]) -> usize {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn silu_is_g_times_sigmoid_and_the_vector_code_matches_the_plain_bit_for_bit() {
        let ffn = 40;
        let gu: Vec<f32> = (0..3 * 2 * ffn)
            .map(|i| ((i * 53 % 97) as f32 - 48.0) * 0.4)
            .collect();
        let plain = silu_mul(&gu, ffn, Lanes::Plain);
        for (r, row) in gu.chunks_exact(2 * ffn).enumerate() {
            for i in 0..ffn {
                let (g, u) = (row[i] as f64, row[ffn + i] as f64);
                let want = g / (1.0 + (-g).exp()) * u;
                let got = plain[r * ffn + i] as f64;
                assert!(
                    (got - want).abs() <= 1e-5 * want.abs().max(1e-3),
                    "{g}, {u}: {got} vs {want}"
                );
            }
        }
        assert_eq!(plain, silu_mul(&gu, ffn, Lanes::Avx512));
        if crate::Kernel::Avx2.available() {
            assert_eq!(plain, silu_mul(&gu, ffn, Lanes::Avx2));
        }
    }

    #[test]
    fn rms_norm_scales_rows_to_unit_root_mean_square() {
        let x = [3.0, 4.0, 0.0, 0.0, 1.0, 1.0];
        let y = rms_norm(&x, &[1.0, 2.0], 0.0);
        let r = (12.5f32).sqrt();
        assert_eq!(y[..2], [3.0 / r, 8.0 / r]);
        assert!(y[2..4].iter().all(|v| v.is_nan() || *v == 0.0));
        assert_eq!(y[4..], [1.0, 2.0]);
    }
}
