//! The 8-bit products with AVX-512 VNNI. A tile of `R` rows × `V` panels (16 columns
//! each) keeps `R·V` i32 sums of the current block and `R·V` f32 results in registers
//! (4 × 3: 24 of the 32 vector registers); each group of four rows of `W` is one
//! 64-byte load per panel and one broadcast of four activation bytes per row, then
//! `R·V` `vpdpbusd`. At each block's end the sums are scaled into the results. Panels
//! are the outer loop, so a group of panels (`3 · 16 · k` bytes: 27 KiB at k = 576) stays
//! in cache while every row tile passes over it.

use std::arch::x86_64::*;

use super::{QActs, QMatrix, BLOCK, PANEL};

/// Whether this CPU runs the kernels here.
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512vnni")
}

/// One block of [`BLOCK`] activations to bytes `q + 128` (`vcvtps2dq` rounds half to
/// even, as the plain-Rust copy does); returns its scale. Bit for bit the plain-Rust
/// result: the same maximum, the same products, the same rounding.
///
/// # Safety
/// The CPU must have AVX-512F; `xs` and `us` are [`BLOCK`] long.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn quantize_block(xs: &[f32], us: &mut [u8]) -> f32 {
    const _: () = assert!(BLOCK == 32);
    let (a, b) = (
        _mm512_loadu_ps(xs.as_ptr()),
        _mm512_loadu_ps(xs.as_ptr().add(16)),
    );
    let amax = _mm512_reduce_max_ps(_mm512_max_ps(_mm512_abs_ps(a), _mm512_abs_ps(b)));
    let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
    let inv = _mm512_set1_ps(1.0 / s);
    let (lo, hi) = (_mm512_set1_epi32(-127), _mm512_set1_epi32(127));
    let off = _mm512_set1_epi32(128);
    for (half, v) in [a, b].into_iter().enumerate() {
        let q = _mm512_cvtps_epi32(_mm512_mul_ps(v, inv));
        let q = _mm512_add_epi32(_mm512_min_epi32(_mm512_max_epi32(q, lo), hi), off);
        _mm_storeu_si128(
            us.as_mut_ptr().add(16 * half) as *mut __m128i,
            _mm512_cvtepi32_epi8(q),
        );
    }
    s
}

/// What one tile reads and writes.
struct Tile {
    /// The tile's first activation byte (row stride `k`).
    x: *const u8,
    /// Its rows' block scales (row stride `kb`).
    sx: *const f32,
    /// Its first panel (panel stride `16 · k`).
    w: *const i8,
    /// Its first column's scales and corrections (block stride `n`).
    sw: *const f32,
    corr: *const f32,
    /// Its first result (row stride `n`).
    out: *mut f32,
    k: usize,
    n: usize,
}

/// `out = a · w`.
///
/// # Safety
/// The CPU must have AVX-512F, BW and VNNI; `a` and `w` as [`QActs::new`] and
/// [`QMatrix::new`] built them, `a.k == w.k`, and `out.len() == a.m * w.n`.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn matmul(a: &QActs, w: &QMatrix, out: &mut [f32]) {
    let (k, n, m) = (w.k, w.n, a.m);
    let panels = n / PANEL;
    let mut p = 0;
    while p < panels {
        let v = (panels - p).min(3);
        let mut r = 0;
        while r < m {
            let rows = (m - r).min(4);
            let t = Tile {
                x: a.u.as_ptr().add(r * k),
                sx: a.scale.as_ptr().add(r * (k / BLOCK)),
                w: w.q.as_ptr().add(p * k * PANEL),
                sw: w.scale.as_ptr().add(p * PANEL),
                corr: w.corr.as_ptr().add(p * PANEL),
                out: out.as_mut_ptr().add(r * n + p * PANEL),
                k,
                n,
            };
            match (rows, v) {
                (4, 3) => tile::<4, 3>(&t),
                (4, 2) => tile::<4, 2>(&t),
                (4, _) => tile::<4, 1>(&t),
                (3, 3) => tile::<3, 3>(&t),
                (3, 2) => tile::<3, 2>(&t),
                (3, _) => tile::<3, 1>(&t),
                (2, 3) => tile::<2, 3>(&t),
                (2, 2) => tile::<2, 2>(&t),
                (2, _) => tile::<2, 1>(&t),
                (_, 3) => tile::<1, 3>(&t),
                (_, 2) => tile::<1, 2>(&t),
                _ => tile::<1, 1>(&t),
            }
            r += rows;
        }
        p += v;
    }
}

/// One tile of `R` rows × `V` panels.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn tile<const R: usize, const V: usize>(t: &Tile) {
    let (k, n) = (t.k, t.n);
    let kb = k / BLOCK;
    let mut o = [[_mm512_setzero_ps(); V]; R];
    for b in 0..kb {
        let mut acc = [[_mm512_setzero_si512(); V]; R];
        for s in b * BLOCK / 4..(b + 1) * BLOCK / 4 {
            let mut wv = [_mm512_setzero_si512(); V];
            for (v, x) in wv.iter_mut().enumerate() {
                *x = _mm512_loadu_si512(t.w.add(v * k * PANEL + s * 4 * PANEL) as *const __m512i);
            }
            for (r, accr) in acc.iter_mut().enumerate() {
                let four = (t.x.add(r * k + s * 4) as *const i32).read_unaligned();
                let xv = _mm512_set1_epi32(four);
                for (a, x) in accr.iter_mut().zip(&wv) {
                    *a = _mm512_dpbusd_epi32(*a, xv, *x);
                }
            }
        }
        for v in 0..V {
            let sw = _mm512_loadu_ps(t.sw.add(b * n + v * PANEL));
            let corr = _mm512_loadu_ps(t.corr.add(b * n + v * PANEL));
            for r in 0..R {
                let sx = _mm512_set1_ps(*t.sx.add(r * kb + b));
                let d = _mm512_fmsub_ps(_mm512_cvtepi32_ps(acc[r][v]), sw, corr);
                o[r][v] = _mm512_fmadd_ps(d, sx, o[r][v]);
            }
        }
    }
    for (r, or) in o.iter().enumerate() {
        for (v, x) in or.iter().enumerate() {
            _mm512_storeu_ps(t.out.add(r * n + v * PANEL), *x);
        }
    }
}
