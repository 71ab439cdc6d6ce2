//! The 8-bit products in plain Rust: the same integers as [`super::avx512`], summed in
//! the same order per block, so the two differ only by f32 rounding.

use super::{packed_index, QActs, QMatrix, BLOCK};

/// `out = a · w`, `out` row-major `(a.m, w.n)`.
pub(super) fn matmul(a: &QActs, w: &QMatrix, out: &mut [f32]) {
    let (k, n, kb) = (w.k, w.n, w.blocks());
    for r in 0..a.m {
        let row = &a.u[r * a.k..(r + 1) * a.k];
        for c in 0..n {
            let mut o = 0f32;
            for b in 0..kb {
                let acc: i32 = (b * BLOCK..(b + 1) * BLOCK)
                    .map(|i| row[i] as i32 * w.q[packed_index(k, i, c)] as i32)
                    .sum();
                // Fused as the vector kernel's are, so the two round alike.
                let t = (acc as f32).mul_add(w.scale[b * n + c], -w.corr[b * n + c]);
                o = t.mul_add(a.scale[r * kb + b], o);
            }
            out[r * n + c] = o;
        }
    }
}
