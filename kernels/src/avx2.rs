//! The integer products with AVX2 (and FMA for the scaling): the same weights, packing
//! and two-byte activations as [`super::avx512`], the same integer sums, so the results
//! are the portable path's bit for bit. AVX2 has no `vpdpbusd`; `vpmaddubsw` multiplies
//! unsigned bytes by signed ones and adds pairs into i16, saturating, and `vpmaddwd`
//! adds pairs of those into i32. The activations are used signed here (`a = u − 128`,
//! flipped once before the product), so a block's sum needs no offset (`start` is the unsigned
//! bytes' offset, and `Σ a · q` is the same integer as `Σ u · q + start`):
//! - **4-bit weights** (Q4_0, Q4_1: every integer in 0..=15): `vpmaddubsw(q, a)`, whose
//!   pairs are at most 2 · 15 · 128 = 3,840, so a block's 8 groups of four rows add up in
//!   i16 (≤ 30,720) before one `vpmaddwd` per byte (by 256 for the first, 1 for the
//!   second) turns them into the block's i32 sum;
//! - **8-bit weights** (Q8_0 and the f32 weights quantised: −127..=127):
//!   `vpmaddubsw(|a|, sign(q, a))` (pairs ≤ 2 · 128 · 127 = 32,512, no saturation), then
//!   `vpmaddwd` per group. A −128 in the weights would overflow the sign trick: such a
//!   matrix ([`super::Range::Full`]) runs the portable code.
//!
//! A tile is `R` rows × one panel (two 8-column halves): its i16 or i32 sums and its f32
//! results in registers (16 of them on AVX2).
//!
//! Two bytes an activation cost two products where VNNI's `vpdpbusd` takes one, and
//! `vpmaddubsw` has no accumulate: per product this path issues about as many vector
//! operations as candle's AVX2 f32 products issue fused multiply-adds, and it measures
//! no faster than them (docs/BENCHMARKS.md). [`super::Kernel::detect`] therefore keeps
//! f32 on CPUs without VNNI; this path is what scores a recording's integers again
//! there ([`super::Kernel::same_integers`]), and `SAYZEN_KERNEL=avx2` forces it.

use std::arch::x86_64::*;

use super::panels::{walk, Tile};
use super::{QActs, QMatrix, Range, BLOCK, PANEL};

/// Whether this CPU runs the kernels here: AVX2 and FMA.
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// `out = a · w`, every one of the `a.m · w.n` results written.
///
/// # Safety
/// The CPU must have AVX2 and FMA; `a` and `w` as [`QActs::new`] and [`QMatrix`] built
/// them but with the bytes signed (`u ^ 0x80`), `a.k == w.k`, `w.range` not
/// [`Range::Full`], and `out` valid for `a.m * w.n` writes.
pub(super) unsafe fn matmul(a: &QActs, w: &QMatrix, out: *mut f32) {
    let nibbles = w.range == Range::Nibbles;
    // SAFETY: the CPU has what the tiles need (this function's contract); each tile is
    // one that `walk` built, of at most 2 rows and one panel (more rows measured no
    // faster: their sums no longer fit the 16 registers).
    let tile = |t: &Tile, rows: usize, _: usize| unsafe {
        match (nibbles, rows) {
            (true, 2) => nibble_tile::<2>(t),
            (true, _) => nibble_tile::<1>(t),
            (false, 2) => signed_tile::<2>(t),
            (false, _) => signed_tile::<1>(t),
        }
    };
    walk(a, w, out, (2, 1), &tile);
}

/// Four (signed) activation bytes at `p`, broadcast.
#[inline(always)]
unsafe fn broadcast(p: *const u8) -> __m256i {
    _mm256_set1_epi32((p as *const i32).read_unaligned())
}

/// A block's i32 sums (`acc`, two halves of a panel per row) scaled into the results `o`,
/// as the portable code does: `o = (acc · d) · s + o`, then `o = mn · Σx + o`.
#[inline(always)]
unsafe fn scale_into<const R: usize>(
    t: &Tile,
    b: usize,
    acc: &[[__m256i; 2]; R],
    o: &mut [[__m256; 2]; R],
) {
    let kb = t.k / BLOCK;
    for h in 0..2 {
        let at = b * t.n + h * 8;
        let d = _mm256_loadu_ps(t.d.add(at));
        for r in 0..R {
            let sx = _mm256_set1_ps(*t.sx.add(r * kb + b));
            let x = _mm256_mul_ps(_mm256_cvtepi32_ps(acc[r][h]), d);
            o[r][h] = _mm256_fmadd_ps(x, sx, o[r][h]);
        }
        if !t.mn.is_null() {
            let mn = _mm256_loadu_ps(t.mn.add(at));
            for (r, or) in o.iter_mut().enumerate() {
                let sum = _mm256_set1_ps(*t.sum.add(r * kb + b));
                or[h] = _mm256_fmadd_ps(mn, sum, or[h]);
            }
        }
    }
}

#[inline(always)]
unsafe fn store<const R: usize>(t: &Tile, o: &[[__m256; 2]; R]) {
    for (r, or) in o.iter().enumerate() {
        for (h, x) in or.iter().enumerate() {
            _mm256_storeu_ps(t.out.add(r * t.n + h * 8), *x);
        }
    }
}

/// One tile of `R` rows × one panel of 4-bit weights (every integer 0..=15).
#[target_feature(enable = "avx2,fma")]
unsafe fn nibble_tile<const R: usize>(t: &Tile) {
    const _: () = assert!(BLOCK == 32 && PANEL == 16);
    let k = t.k;
    let (k256, ones) = (_mm256_set1_epi16(256), _mm256_set1_epi16(1));
    let mut o = [[_mm256_setzero_ps(); 2]; R];
    for b in 0..k / BLOCK {
        let mut hi = [[_mm256_setzero_si256(); 2]; R];
        let mut lo = [[_mm256_setzero_si256(); 2]; R];
        for s in b * BLOCK / 4..(b + 1) * BLOCK / 4 {
            let wp = t.w.add(s * 4 * PANEL);
            let w = [
                _mm256_loadu_si256(wp as *const __m256i),
                _mm256_loadu_si256(wp.add(32) as *const __m256i),
            ];
            for r in 0..R {
                let at = r * k + s * 4;
                let (x1, x2) = (broadcast(t.x1.add(at)), broadcast(t.x2.add(at)));
                for h in 0..2 {
                    hi[r][h] = _mm256_add_epi16(hi[r][h], _mm256_maddubs_epi16(w[h], x1));
                    lo[r][h] = _mm256_add_epi16(lo[r][h], _mm256_maddubs_epi16(w[h], x2));
                }
            }
        }
        let mut acc = [[_mm256_setzero_si256(); 2]; R];
        for r in 0..R {
            for h in 0..2 {
                acc[r][h] = _mm256_add_epi32(
                    _mm256_madd_epi16(hi[r][h], k256),
                    _mm256_madd_epi16(lo[r][h], ones),
                );
            }
        }
        scale_into(t, b, &acc, &mut o);
    }
    store(t, &o);
}

/// One tile of `R` rows × one panel of 8-bit weights (every integer −127..=127).
#[target_feature(enable = "avx2,fma")]
unsafe fn signed_tile<const R: usize>(t: &Tile) {
    let k = t.k;
    let (k256, ones) = (_mm256_set1_epi16(256), _mm256_set1_epi16(1));
    let mut o = [[_mm256_setzero_ps(); 2]; R];
    for b in 0..k / BLOCK {
        let mut acc = [[_mm256_setzero_si256(); 2]; R];
        for s in b * BLOCK / 4..(b + 1) * BLOCK / 4 {
            let wp = t.w.add(s * 4 * PANEL);
            let w = [
                _mm256_loadu_si256(wp as *const __m256i),
                _mm256_loadu_si256(wp.add(32) as *const __m256i),
            ];
            for (r, ar) in acc.iter_mut().enumerate() {
                let at = r * k + s * 4;
                let (x1, x2) = (broadcast(t.x1.add(at)), broadcast(t.x2.add(at)));
                let (a1, a2) = (_mm256_abs_epi8(x1), _mm256_abs_epi8(x2));
                for (a, w) in ar.iter_mut().zip(&w) {
                    let p1 = _mm256_maddubs_epi16(a1, _mm256_sign_epi8(*w, x1));
                    let p2 = _mm256_maddubs_epi16(a2, _mm256_sign_epi8(*w, x2));
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(p1, k256));
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(p2, ones));
                }
            }
        }
        scale_into(t, b, &acc, &mut o);
    }
    store(t, &o);
}
