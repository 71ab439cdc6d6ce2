//! The integer products in plain Rust: the same integers as [`super::avx512`], summed
//! in the same order per block, so the two differ only by f32 rounding.

use super::{packed_index, QActs, QMatrix, BLOCK};

/// `out = a · w`, `out` row-major `(a.m, w.n)`.
pub(super) fn matmul(a: &QActs, w: &QMatrix, out: &mut [f32]) {
    let (k, n, kb) = (w.k, w.n, w.blocks());
    for r in 0..a.m {
        let (u1, u2) = (&a.u1[r * a.k..(r + 1) * a.k], &a.u2[r * a.k..(r + 1) * a.k]);
        for c in 0..n {
            let mut o = 0f32;
            for b in 0..kb {
                let dot = |u: &[u8]| -> i32 {
                    (b * BLOCK..(b + 1) * BLOCK)
                        .map(|i| u[i] as i32 * w.q[packed_index(k, i, c)] as i32)
                        .sum()
                };
                let start = w.start[b * n + c];
                let acc = (dot(u1) << 8) + start + dot(u2);
                // Fused as the vector kernel's are, so the two round alike.
                o = (acc as f32 * w.d[b * n + c]).mul_add(a.scale[r * kb + b], o);
                if let Some(mn) = w.mn.get(b * n + c) {
                    o = mn.mul_add(a.sum[r * kb + b], o);
                }
            }
            out[r * n + c] = o;
        }
    }
}
