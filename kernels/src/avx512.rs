//! The integer products with AVX-512 VNNI. A tile of `R` rows × `V` panels (16 columns
//! each) keeps `2·R·V` i32 sums of the current block (one per activation byte) and `R·V`
//! f32 results in registers (4 × 2: 24 of the 32 vector registers). Per block, each
//! group of four rows of `W` is one 64-byte load per panel and two broadcasts of four
//! activation bytes per row, then `2·R·V` `vpdpbusd`; at the block's end the sums are
//! joined and scaled into the results. Panels are the outer loop, so a pair of panels
//! (`2 · 16 · k` bytes: 18 KiB at k = 576) stays in cache while every row tile passes over
//! it. (One set of sums, shifted between two passes over the block, keeps 4 × 3 tiles in
//! registers only on paper: the compiler spills them; measured slower.)

use std::arch::x86_64::*;

use super::panels::{walk, Tile};
use super::{QActs, QMatrix, BLOCK, PANEL};

/// Whether this CPU has AVX-512F (the elementwise vector code's need).
pub(super) fn has_avx512f() -> bool {
    is_x86_feature_detected!("avx512f")
}

/// Whether this CPU runs the kernels here.
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512vnni")
}

/// One block of [`BLOCK`] activations to two bytes each (`vcvtps2dq` rounds half to
/// even, as the plain-Rust copy does); returns the first byte's scale. Bit for bit the plain-Rust result: the same
/// maximum, the same products and differences, the same rounding.
///
/// # Safety
/// The CPU must have AVX-512F; `xs`, `u1` and `u2` are [`BLOCK`] long.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn split_block(xs: &[f32], u1: &mut [u8], u2: &mut [u8]) -> f32 {
    const _: () = assert!(BLOCK == 32);
    let (a, b) = (
        _mm512_loadu_ps(xs.as_ptr()),
        _mm512_loadu_ps(xs.as_ptr().add(16)),
    );
    let amax = _mm512_reduce_max_ps(_mm512_max_ps(_mm512_abs_ps(a), _mm512_abs_ps(b)));
    let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
    let inv = _mm512_set1_ps(1.0 / s);
    let (lo1, lo2, hi) = (
        _mm512_set1_epi32(-127),
        _mm512_set1_epi32(-128),
        _mm512_set1_epi32(127),
    );
    let (off, k256) = (_mm512_set1_epi32(128), _mm512_set1_ps(256.0));
    for (half, v) in [a, b].into_iter().enumerate() {
        let t = _mm512_mul_ps(v, inv);
        let a1 = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvtps_epi32(t), lo1), hi);
        let rest = _mm512_mul_ps(_mm512_sub_ps(t, _mm512_cvtepi32_ps(a1)), k256);
        let a2 = _mm512_min_epi32(_mm512_max_epi32(_mm512_cvtps_epi32(rest), lo2), hi);
        for (u, q) in [(&mut *u1, a1), (&mut *u2, a2)] {
            _mm_storeu_si128(
                u.as_mut_ptr().add(16 * half) as *mut __m128i,
                _mm512_cvtepi32_epi8(_mm512_add_epi32(q, off)),
            );
        }
    }
    s
}

/// `out = a · w`, every one of the `a.m · w.n` results written.
///
/// # Safety
/// The CPU must have AVX-512F, BW and VNNI; `a` and `w` as [`QActs::new`] and
/// [`QMatrix::new`] built them, `a.k == w.k`, and `out` valid for `a.m * w.n` writes.
pub(super) unsafe fn matmul(a: &QActs, w: &QMatrix, out: *mut f32) {
    // SAFETY: the CPU has what `tile` needs (this function's contract); each tile is one
    // that `walk` built, of at most 4 rows and 2 panels.
    walk(a, w, out, (4, 2), &|t, rows, v| unsafe {
        match (rows, v) {
            (4, 2) => tile::<4, 2>(t),
            (4, _) => tile::<4, 1>(t),
            (3, 2) => tile::<3, 2>(t),
            (3, _) => tile::<3, 1>(t),
            (2, 2) => tile::<2, 2>(t),
            (2, _) => tile::<2, 1>(t),
            (_, 2) => tile::<1, 2>(t),
            _ => tile::<1, 1>(t),
        }
    });
}

/// One tile of `R` rows × `V` panels.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn tile<const R: usize, const V: usize>(t: &Tile) {
    let (k, n) = (t.k, t.n);
    let kb = k / BLOCK;
    let mut o = [[_mm512_setzero_ps(); V]; R];
    for b in 0..kb {
        // The block's products with both bytes of the activations, summed apart (the
        // second's from both offsets), then joined.
        let mut hi = [[_mm512_setzero_si512(); V]; R];
        let mut lo = [[_mm512_setzero_si512(); V]; R];
        for v in 0..V {
            for l in lo.iter_mut() {
                l[v] = _mm512_loadu_si512(t.start.add(b * n + v * PANEL) as *const __m512i);
            }
        }
        for s in b * BLOCK / 4..(b + 1) * BLOCK / 4 {
            let mut wv = [_mm512_setzero_si512(); V];
            for (v, w) in wv.iter_mut().enumerate() {
                *w = _mm512_loadu_si512(t.w.add(v * k * PANEL + s * 4 * PANEL) as *const __m512i);
            }
            for r in 0..R {
                let at = r * k + s * 4;
                let x1 = _mm512_set1_epi32((t.x1.add(at) as *const i32).read_unaligned());
                let x2 = _mm512_set1_epi32((t.x2.add(at) as *const i32).read_unaligned());
                for v in 0..V {
                    hi[r][v] = _mm512_dpbusd_epi32(hi[r][v], x1, wv[v]);
                    lo[r][v] = _mm512_dpbusd_epi32(lo[r][v], x2, wv[v]);
                }
            }
        }
        let mut acc = [[_mm512_setzero_si512(); V]; R];
        for r in 0..R {
            for v in 0..V {
                acc[r][v] = _mm512_add_epi32(_mm512_slli_epi32::<8>(hi[r][v]), lo[r][v]);
            }
        }
        for v in 0..V {
            let at = b * n + v * PANEL;
            let d = _mm512_loadu_ps(t.d.add(at));
            for r in 0..R {
                let sx = _mm512_set1_ps(*t.sx.add(r * kb + b));
                let x = _mm512_mul_ps(_mm512_cvtepi32_ps(acc[r][v]), d);
                o[r][v] = _mm512_fmadd_ps(x, sx, o[r][v]);
            }
            if !t.mn.is_null() {
                let mn = _mm512_loadu_ps(t.mn.add(at));
                for (r, or) in o.iter_mut().enumerate() {
                    let sum = _mm512_set1_ps(*t.sum.add(r * kb + b));
                    or[v] = _mm512_fmadd_ps(mn, sum, or[v]);
                }
            }
        }
    }
    for (r, or) in o.iter().enumerate() {
        for (v, x) in or.iter().enumerate() {
            _mm512_storeu_ps(t.out.add(r * n + v * PANEL), *x);
        }
    }
}
