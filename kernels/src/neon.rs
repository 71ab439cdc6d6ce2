//! The integer products with aarch64 NEON: the same weights, packing and two-byte
//! activations as [`super::avx512`], the same integer sums, so the results are the
//! portable path's bit for bit. The activations are used signed (`a = u − 128`, flipped
//! once before the product), so a block's sum needs no offset, and signed weights need
//! no trick: every 8-bit weight, −128 too, multiplies exactly.
//!
//! A group of four rows of a 4-column quarter of a panel is 16 bytes, and a row's four
//! activation bytes are broadcast to the four lanes: one `sdot` (the `dotprod`
//! extension, Armv8.4 and Cortex-A55/A76 and later, Apple silicon) adds each column's four
//! products into its i32 lane. Without `dotprod` the same sums come from `smull` /
//! `smull2` (i8 × i8 → i16, never saturating: |−128 · −128| < 2¹⁵), `saddlp` and `addp`.
//! A tile is `R` rows × one panel (four quarters): two i32 sums per row and quarter (one
//! per activation byte) and the f32 results in registers (32 of them on aarch64).

use std::arch::aarch64::*;

use super::panels::{walk, Tile};
use super::{QActs, QMatrix, BLOCK, PANEL};

/// Whether this CPU has the `dotprod` extension (`sdot`).
pub(super) fn has_dotprod() -> bool {
    std::arch::is_aarch64_feature_detected!("dotprod")
}

/// NEON is part of every aarch64 CPU.
pub(super) fn available() -> bool {
    true
}

/// `out = a · w`, every one of the `a.m · w.n` results written.
///
/// # Safety
/// `a` and `w` as [`QActs::new`] and [`QMatrix`] built them but with the bytes signed
/// (`u ^ 0x80`), `a.k == w.k`, and `out` valid for `a.m * w.n` writes.
pub(super) unsafe fn matmul(a: &QActs, w: &QMatrix, out: *mut f32) {
    let dot = has_dotprod();
    // SAFETY: each tile is one that `walk` built, of at most 2 rows and one panel; the
    // `sdot` tiles run only where the CPU has `dotprod`.
    let tile = |t: &Tile, rows: usize, _: usize| unsafe {
        match (dot, rows) {
            (true, 2) => tile_sdot::<2>(t),
            (true, _) => tile_sdot::<1>(t),
            (false, 2) => tile_plain::<2>(t),
            (false, _) => tile_plain::<1>(t),
        }
    };
    walk(a, w, out, (2, 1), &tile);
}

/// `acc + Σ_t w[4c + t] · x[4c + t]` per lane `c` with `sdot`.
#[inline(always)]
unsafe fn sdot(acc: int32x4_t, w: int8x16_t, x: int8x16_t) -> int32x4_t {
    let mut acc = acc;
    // SAFETY: the callers run only where the CPU has `dotprod`.
    std::arch::asm!(
        "sdot {acc:v}.4s, {w:v}.16b, {x:v}.16b",
        acc = inout(vreg) acc,
        w = in(vreg) w,
        x = in(vreg) x,
        options(pure, nomem, nostack, preserves_flags)
    );
    acc
}

/// The same sums as [`sdot`] with base NEON.
#[inline(always)]
unsafe fn dot_plain(acc: int32x4_t, w: int8x16_t, x: int8x16_t) -> int32x4_t {
    let lo = vpaddlq_s16(vmull_s8(vget_low_s8(w), vget_low_s8(x)));
    let hi = vpaddlq_s16(vmull_high_s8(w, x));
    vaddq_s32(acc, vpaddq_s32(lo, hi))
}

/// Four (signed) activation bytes at `p`, in each of the four lanes.
#[inline(always)]
unsafe fn broadcast(p: *const u8) -> int8x16_t {
    vreinterpretq_s8_s32(vdupq_n_s32((p as *const i32).read_unaligned()))
}

macro_rules! tile_fn {
    ($name:ident, $dot:ident, $features:literal) => {
        /// One tile of `R` rows × one panel.
        #[target_feature(enable = $features)]
        unsafe fn $name<const R: usize>(t: &Tile) {
            const _: () = assert!(BLOCK == 32 && PANEL == 16);
            let (k, n) = (t.k, t.n);
            let kb = k / BLOCK;
            let mut o = [[vdupq_n_f32(0.0); 4]; R];
            for b in 0..kb {
                let mut hi = [[vdupq_n_s32(0); 4]; R];
                let mut lo = [[vdupq_n_s32(0); 4]; R];
                for s in b * BLOCK / 4..(b + 1) * BLOCK / 4 {
                    let wp = t.w.add(s * 4 * PANEL);
                    let w: [int8x16_t; 4] = std::array::from_fn(|j| vld1q_s8(wp.add(16 * j)));
                    for r in 0..R {
                        let at = r * k + s * 4;
                        let (x1, x2) = (broadcast(t.x1.add(at)), broadcast(t.x2.add(at)));
                        for j in 0..4 {
                            hi[r][j] = $dot(hi[r][j], w[j], x1);
                            lo[r][j] = $dot(lo[r][j], w[j], x2);
                        }
                    }
                }
                for j in 0..4 {
                    let at = b * n + 4 * j;
                    let d = vld1q_f32(t.d.add(at));
                    for r in 0..R {
                        let acc = vaddq_s32(vshlq_n_s32::<8>(hi[r][j]), lo[r][j]);
                        let x = vmulq_f32(vcvtq_f32_s32(acc), d);
                        o[r][j] = vfmaq_f32(o[r][j], x, vdupq_n_f32(*t.sx.add(r * kb + b)));
                    }
                    if !t.mn.is_null() {
                        let mn = vld1q_f32(t.mn.add(at));
                        for (r, or) in o.iter_mut().enumerate() {
                            let sum = vdupq_n_f32(*t.sum.add(r * kb + b));
                            or[j] = vfmaq_f32(or[j], mn, sum);
                        }
                    }
                }
            }
            for (r, or) in o.iter().enumerate() {
                for (j, x) in or.iter().enumerate() {
                    vst1q_f32(t.out.add(r * n + 4 * j), *x);
                }
            }
        }
    };
}

tile_fn!(tile_sdot, sdot, "neon,dotprod");
tile_fn!(tile_plain, dot_plain, "neon");
