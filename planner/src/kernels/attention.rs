//! The integer path's attention on plain vectors, one layer's key/value heads at a time:
//! the query rows against the cached and the new keys, the masked softmax, the values'
//! weighted sum. Keys in chunks of [`CHUNK`]: a chunk that every row of a tile of
//! [`ROWS`] query rows is masked from is skipped in both products (a causal prefill skips
//! about half, a step's tree most of the new tokens), and the cache and the new tokens
//! are read where they lie (no joined copy per layer). Each tile's scores stay in a
//! buffer of its own, so the tiles split over the forward's threads.
//!
//! The vector code (AVX-512F, `head_dim` 64) and the plain code run the same fused
//! multiply-adds in the same order, so the scores do not depend on which ran; a skipped
//! chunk's weights are exactly 0 and a sum that starts at +0 is not changed by adding
//! them.

use super::softmax::softmax_row;

/// Keys per chunk (one vector of f32 lanes).
pub const CHUNK: usize = 16;
/// Query rows per tile.
pub const ROWS: usize = 4;

/// One layer's attention inputs, every slice row-major.
pub struct Heads<'a> {
    /// Queries `(n_kv, rep · m, hd)`, scaled and turned: query head `g · rep + j`'s row
    /// `r` at `(g, j · m + r)`.
    pub q: &'a [f32],
    /// The cache's keys and values `(n_kv, t0, hd)`.
    pub k_cache: &'a [f32],
    pub v_cache: &'a [f32],
    /// The new tokens' keys and values `(n_kv, m, hd)`, turned.
    pub k_new: &'a [f32],
    pub v_new: &'a [f32],
    /// `(m, t0 + m)`: 0 where a row may look, −∞ where not.
    pub mask: &'a [f32],
    pub m: usize,
    pub t0: usize,
    pub n_kv: usize,
    pub rep: usize,
    pub hd: usize,
}

impl Heads<'_> {
    fn t(&self) -> usize {
        self.t0 + self.m
    }

    /// Key or value `j` (cache first, then the new tokens) of head `g`.
    fn row<'s>(&self, cache: &'s [f32], new: &'s [f32], g: usize, j: usize) -> &'s [f32] {
        let hd = self.hd;
        match j < self.t0 {
            true => &cache[(g * self.t0 + j) * hd..][..hd],
            false => &new[(g * self.m + j - self.t0) * hd..][..hd],
        }
    }
}

/// The attention's output `(m, n_kv · rep · hd)`: row `r`, query head `h` at `h · hd`.
/// `simd`: the vector code where the CPU has AVX-512F and `hd` is 64.
pub fn attend(h: &Heads, simd: bool) -> Vec<f32> {
    let (t, hd) = (h.t(), h.hd);
    let simd = simd && hd == 64 && super::has_avx512f();
    let chunks = t.div_ceil(CHUNK);
    // The keys transposed per head, `(n_kv, hd, chunks · CHUNK)`, zero past `t`: a chunk
    // of keys' values of one dimension is one vector load.
    let tp = chunks * CHUNK;
    let mut kt = vec![0f32; h.n_kv * hd * tp];
    for g in 0..h.n_kv {
        for j in 0..t {
            for (d, &x) in h.row(h.k_cache, h.k_new, g, j).iter().enumerate() {
                kt[(g * hd + d) * tp + j] = x;
            }
        }
    }
    // Which chunks each mask row may look into.
    let live: Vec<bool> = h
        .mask
        .chunks_exact(t)
        .flat_map(|row| {
            row.chunks(CHUNK)
                .map(|c| c.iter().any(|&v| v != f32::NEG_INFINITY))
        })
        .collect();
    let rows = h.rep * h.m;
    let tiles: Vec<(usize, usize)> = (0..h.n_kv)
        .flat_map(|g| (0..rows).step_by(ROWS).map(move |r| (g, r)))
        .collect();
    let mut out = vec![0f32; h.m * h.n_kv * h.rep * hd];
    let at = Out(out.as_mut_ptr());
    let run = |part: usize, of: usize| {
        let mut s = vec![0f32; ROWS * t];
        for &(g, r0) in tiles.iter().skip(part).step_by(of) {
            // SAFETY: each tile writes only its own rows' heads (see `tile`).
            unsafe { tile(h, (g, r0), &kt, &live, &mut s, at, simd) };
        }
    };
    let work = rows * h.n_kv * t * hd;
    if super::threads() >= 2 && work >= 1 << 18 {
        // Alternate tiles to each thread: a causal mask's later rows cost more.
        super::on_pool(|| rayon::join(|| run(0, 2), || run(1, 2)));
    } else {
        run(0, 1);
    }
    out
}

/// The output, shared by the threads whose tiles write disjoint parts of it.
#[derive(Clone, Copy)]
struct Out(*mut f32);
// SAFETY: each tile writes only its own rows' heads (see `attend`).
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// One tile: query rows `r0..` of head `g` (at most [`ROWS`]), through its own score
/// buffer `s` (`ROWS · t`).
///
/// # Safety
/// `out` is valid for `m · n_kv · rep · hd` writes and no other tile writes these rows'
/// heads; with `simd`, the CPU has AVX-512F and `hd` is 64.
unsafe fn tile(
    h: &Heads,
    (g, r0): (usize, usize),
    kt: &[f32],
    live: &[bool],
    s: &mut [f32],
    out: Out,
    simd: bool,
) {
    let (t, hd, m) = (h.t(), h.hd, h.m);
    let n = (h.rep * m - r0).min(ROWS);
    let chunks = t.div_ceil(CHUNK);
    let tile_live: Vec<usize> = (0..chunks)
        .filter(|&c| (r0..r0 + n).any(|r| live[(r % m) * chunks + c]))
        .collect();
    let q = |i: usize| &h.q[(g * h.rep * m + r0 + i) * hd..][..hd];
    let s = &mut s[..n * t];
    s.fill(0.0);
    for &c in &tile_live {
        let keys = c * CHUNK..(c * CHUNK + CHUNK).min(t);
        let kt_g = &kt[g * hd * chunks * CHUNK..];
        if simd && n == ROWS {
            simd::scores4(
                [q(0), q(1), q(2), q(3)],
                kt_g,
                chunks * CHUNK,
                c,
                keys.len(),
                s,
                t,
            );
        } else {
            for i in 0..n {
                for j in keys.clone() {
                    let mut acc = 0f32;
                    for (d, &x) in q(i).iter().enumerate() {
                        acc = x.mul_add(kt_g[d * chunks * CHUNK + j], acc);
                    }
                    s[i * t + j] = acc;
                }
            }
        }
    }
    for (i, row) in s.chunks_exact_mut(t).enumerate() {
        softmax_row(row, &h.mask[((r0 + i) % m) * t..][..t], simd);
    }
    let mut acc = vec![0f32; n * hd];
    if simd && n == ROWS {
        simd::weighted4(h, g, &tile_live, s, &mut acc);
    } else {
        for &c in &tile_live {
            for j in c * CHUNK..(c * CHUNK + CHUNK).min(t) {
                let v = h.row(h.v_cache, h.v_new, g, j);
                for i in 0..n {
                    let p = s[i * t + j];
                    for (a, &x) in acc[i * hd..(i + 1) * hd].iter_mut().zip(v) {
                        *a = p.mul_add(x, *a);
                    }
                }
            }
        }
    }
    let width = h.n_kv * h.rep * hd;
    for i in 0..n {
        let (j, r) = ((r0 + i) / m, (r0 + i) % m);
        let head = g * h.rep + j;
        // SAFETY: row `r`, head `head` lies inside `out`; only this tile writes it.
        let dst = std::slice::from_raw_parts_mut(out.0.add(r * width + head * hd), hd);
        dst.copy_from_slice(&acc[i * hd..(i + 1) * hd]);
    }
}

#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
mod simd {
    use std::arch::x86_64::*;

    use super::{Heads, CHUNK};

    /// Four rows' scores against chunk `c` of the transposed keys `kt` (row stride `tp`),
    /// the first `len` of its keys written to `s` (row stride `t`); `hd` 64.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn scores4(
        q: [&[f32]; 4],
        kt: &[f32],
        tp: usize,
        c: usize,
        len: usize,
        s: &mut [f32],
        t: usize,
    ) {
        let mut acc = [_mm512_setzero_ps(); 4];
        for d in 0..64 {
            let k = _mm512_loadu_ps(kt[d * tp + c * CHUNK..][..CHUNK].as_ptr());
            for (a, q) in acc.iter_mut().zip(q) {
                *a = _mm512_fmadd_ps(_mm512_set1_ps(q[d]), k, *a);
            }
        }
        let keep = ((1u32 << len) - 1) as u16;
        for (i, a) in acc.iter().enumerate() {
            let dst = &mut s[i * t + c * CHUNK..][..len];
            _mm512_mask_storeu_ps(dst.as_mut_ptr(), keep, *a);
        }
    }

    /// `acc` (`4 · 64`) = the four rows' weights `s` (row stride `t`) times head `g`'s
    /// values, over the keys of the chunks `live`, in order.
    ///
    /// # Safety
    /// The CPU must have AVX-512F; `h.hd` is 64.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn weighted4(
        h: &Heads,
        g: usize,
        live: &[usize],
        s: &[f32],
        acc: &mut [f32],
    ) {
        let t = h.t();
        let mut a = [[_mm512_setzero_ps(); 4]; 4];
        for &c in live {
            for j in c * CHUNK..(c * CHUNK + CHUNK).min(t) {
                let v = &h.row(h.v_cache, h.v_new, g, j)[..64];
                let vs = [0, 16, 32, 48].map(|o| _mm512_loadu_ps(v[o..].as_ptr()));
                for (i, ai) in a.iter_mut().enumerate() {
                    let p = _mm512_set1_ps(s[i * t + j]);
                    for (al, v) in ai.iter_mut().zip(&vs) {
                        *al = _mm512_fmadd_ps(p, *v, *al);
                    }
                }
            }
        }
        for (i, ai) in a.iter().enumerate() {
            for (l, al) in ai.iter().enumerate() {
                _mm512_storeu_ps(acc[i * 64 + l * 16..][..16].as_mut_ptr(), *al);
            }
        }
    }
}

/// Other targets: never reached (`simd` is false there).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
mod simd {
    pub(super) unsafe fn scores4(
        _: [&[f32]; 4],
        _: &[f32],
        _: usize,
        _: usize,
        _: usize,
        _: &mut [f32],
        _: usize,
    ) {
        unreachable!("no vector attention on this target")
    }
    pub(super) unsafe fn weighted4(
        _: &super::Heads,
        _: usize,
        _: &[usize],
        _: &[f32],
        _: &mut [f32],
    ) {
        unreachable!("no vector attention on this target")
    }
}
