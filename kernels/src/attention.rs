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

use super::softmax::{exp, lanes_sum, LANES};
use super::Lanes;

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
    /// [`live_chunks`] of `mask` (the same for every layer of a forward).
    pub live: &'a [bool],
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

/// Which chunks of [`CHUNK`] keys each row of `mask` (`t` wide) may look into: row by
/// row, `t.div_ceil(CHUNK)` each.
pub fn live_chunks(mask: &[f32], t: usize) -> Vec<bool> {
    mask.chunks_exact(t.max(1))
        .flat_map(|row| {
            row.chunks(CHUNK)
                .map(|c| c.iter().any(|&v| v != f32::NEG_INFINITY))
        })
        .collect()
}

/// The attention's output `(m, n_kv · rep · hd)`: row `r`, query head `h` at `h · hd`.
/// `lanes`: the AVX-512 code where the CPU has AVX-512F and `hd` is 64; the plain code
/// compiled for AVX2 and FMA ([`Lanes::Avx2`]), or as built.
pub fn attend(h: &Heads, lanes: Lanes) -> Vec<f32> {
    let (t, hd) = (h.t(), h.hd);
    let lanes = match lanes {
        Lanes::Avx512 if hd == 64 && super::has_avx512f() => Lanes::Avx512,
        Lanes::Avx512 | Lanes::Plain => Lanes::Plain,
        Lanes::Avx2 => Lanes::Avx2,
    };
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
    let rows = h.rep * h.m;
    let tiles: Vec<(usize, usize)> = (0..h.n_kv)
        .flat_map(|g| (0..rows).step_by(ROWS).map(move |r| (g, r)))
        .collect();
    let mut out = vec![0f32; h.m * h.n_kv * h.rep * hd];
    let at = Out(out.as_mut_ptr());
    let run = |part: usize, of: usize| {
        let mut s = vec![0f32; ROWS * tp];
        for &(g, r0) in tiles.iter().skip(part).step_by(of) {
            // SAFETY: each tile writes only its own rows' heads (see `tile`).
            unsafe { tile(h, (g, r0), &kt, &mut s, at, lanes) };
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
/// buffer `s` (`ROWS` rows of `chunks · CHUNK`, only the live chunks written).
///
/// # Safety
/// `out` is valid for `m · n_kv · rep · hd` writes and no other tile writes these rows'
/// heads; with [`Lanes::Avx512`], the CPU has AVX-512F and `hd` is 64; with
/// [`Lanes::Avx2`], it has AVX2 and FMA.
unsafe fn tile(
    h: &Heads,
    (g, r0): (usize, usize),
    kt: &[f32],
    s: &mut [f32],
    out: Out,
    lanes: Lanes,
) {
    let (t, hd, m) = (h.t(), h.hd, h.m);
    let n = (h.rep * m - r0).min(ROWS);
    let chunks = t.div_ceil(CHUNK);
    let tp = chunks * CHUNK;
    let tile_live: Vec<usize> = (0..chunks)
        .filter(|&c| (r0..r0 + n).any(|r| h.live[(r % m) * chunks + c]))
        .collect();
    let q: Vec<&[f32]> = (0..n)
        .map(|i| &h.q[(g * h.rep * m + r0 + i) * hd..][..hd])
        .collect();
    let kt_g = &kt[g * hd * tp..][..hd * tp];
    // The tile's output rows (on the stack for heads up to 64 wide).
    let (mut small, mut big) = ([0f32; ROWS * 64], Vec::new());
    let acc = match n * hd <= small.len() {
        true => &mut small[..n * hd],
        false => {
            big.resize(n * hd, 0f32);
            &mut big[..]
        }
    };
    let t = TileIn {
        h,
        at: (g, r0),
        q: &q,
        kt: kt_g,
        live: &tile_live,
    };
    match lanes {
        Lanes::Avx512 => match n {
            4 => simd::tile::<4>(&t, s, acc),
            3 => simd::tile::<3>(&t, s, acc),
            2 => simd::tile::<2>(&t, s, acc),
            _ => simd::tile::<1>(&t, s, acc),
        },
        Lanes::Avx2 => simd::plain_tile_avx2(&t, s, acc),
        Lanes::Plain => plain_tile(&t, s, acc),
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

/// One tile's inputs: the layer's heads, the head and first query row, the tile's query
/// rows, the head's keys transposed, the live chunks.
#[derive(Clone, Copy)]
struct TileIn<'a> {
    h: &'a Heads<'a>,
    at: (usize, usize),
    q: &'a [&'a [f32]],
    kt: &'a [f32],
    live: &'a [usize],
}

/// [`tile`]'s work in plain Rust, the vector code's operations in its order: each live
/// chunk's scores (a fused multiply-add per dimension), plus the mask (−∞ past `t`);
/// the largest; `e^(s − max)` summed in 16 lanes over the live chunks, the lanes summed
/// as [`lanes_sum`]; the weights (each exponential over the sum) times the values over
/// the live chunks' keys.
#[inline(always)]
fn plain_tile(t: &TileIn, s: &mut [f32], acc: &mut [f32]) {
    let TileIn {
        h,
        at: (g, r0),
        q,
        kt,
        live,
    } = *t;
    let (t, hd, m) = (h.t(), h.hd, h.m);
    let tp = t.div_ceil(CHUNK) * CHUNK;
    for (i, q) in q.iter().enumerate() {
        let row = &mut s[i * tp..(i + 1) * tp];
        let mask = &h.mask[((r0 + i) % m) * t..][..t];
        for &c in live {
            for j in c * CHUNK..(c + 1) * CHUNK {
                let mut a = 0f32;
                for (d, &x) in q.iter().enumerate() {
                    a = x.mul_add(kt[d * tp + j], a);
                }
                row[j] = a + mask.get(j).copied().unwrap_or(f32::NEG_INFINITY);
            }
        }
        let max = live
            .iter()
            .flat_map(|&c| &row[c * CHUNK..(c + 1) * CHUNK])
            .fold(f32::NEG_INFINITY, |a, &b| a.max(b));
        let mut lanes = [0f32; LANES];
        for &c in live {
            for (l, v) in row[c * CHUNK..(c + 1) * CHUNK].iter_mut().enumerate() {
                *v = exp(*v - max);
                lanes[l] += *v;
            }
        }
        let inv = 1.0 / lanes_sum(lanes);
        let out = &mut acc[i * hd..(i + 1) * hd];
        for &c in live {
            let keys = c * CHUNK..((c + 1) * CHUNK).min(t);
            for (j, &w) in keys.clone().zip(&row[keys]) {
                let p = w * inv;
                for (a, &x) in out.iter_mut().zip(h.row(h.v_cache, h.v_new, g, j)) {
                    *a = p.mul_add(x, *a);
                }
            }
        }
    }
}

#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
mod simd {
    use std::arch::x86_64::*;

    use super::super::softmax::{lanes_sum, simd::exp16, LANES};
    use super::{TileIn, CHUNK};

    /// [`super::plain_tile`] compiled for AVX2 and FMA: the same operations in the same
    /// order (`mul_add` one instruction instead of a call to libm).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn plain_tile_avx2(t: &TileIn, s: &mut [f32], acc: &mut [f32]) {
        super::plain_tile(t, s, acc)
    }

    /// [`super::plain_tile`] with AVX-512 for `R` rows and `hd` 64 (`acc` `R · 64`).
    ///
    /// # Safety
    /// The CPU must have AVX-512F; `h.hd` is 64, `q` has `R` rows.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile<const R: usize>(t: &TileIn, s: &mut [f32], acc: &mut [f32]) {
        let TileIn {
            h,
            at: (g, r0),
            q,
            kt,
            live,
        } = *t;
        let (t, m) = (h.t(), h.m);
        let tp = t.div_ceil(CHUNK) * CHUNK;
        let ninf = _mm512_set1_ps(f32::NEG_INFINITY);
        let mut max = [ninf; R];
        let masks: [&[f32]; R] = std::array::from_fn(|i| &h.mask[((r0 + i) % m) * t..][..t]);
        // Two chunks at a time where there are two: two key loads serve each row's
        // broadcast.
        for pair in live.chunks(2) {
            let (c0, c1) = (pair[0], pair[pair.len() - 1]);
            let mut a = [[_mm512_setzero_ps(); 2]; R];
            for d in 0..64 {
                let row = &kt[d * tp..][..tp];
                let k0 = _mm512_loadu_ps(row[c0 * CHUNK..][..CHUNK].as_ptr());
                let k1 = _mm512_loadu_ps(row[c1 * CHUNK..][..CHUNK].as_ptr());
                for (a, q) in a.iter_mut().zip(q) {
                    let x = _mm512_set1_ps(*q.get_unchecked(d));
                    a[0] = _mm512_fmadd_ps(x, k0, a[0]);
                    a[1] = _mm512_fmadd_ps(x, k1, a[1]);
                }
            }
            for (n, &c) in pair.iter().enumerate() {
                let len = (t - c * CHUNK).min(CHUNK);
                let keep = ((1u32 << len) - 1) as u16;
                for i in 0..R {
                    let mk = _mm512_mask_loadu_ps(ninf, keep, masks[i][c * CHUNK..].as_ptr());
                    let v = _mm512_add_ps(a[i][n], mk);
                    max[i] = _mm512_max_ps(max[i], v);
                    _mm512_storeu_ps(s[i * tp + c * CHUNK..][..CHUNK].as_mut_ptr(), v);
                }
            }
        }
        let mut inv = [_mm512_setzero_ps(); R];
        for i in 0..R {
            let mx = _mm512_set1_ps(_mm512_reduce_max_ps(max[i]));
            let mut sum = _mm512_setzero_ps();
            for &c in live {
                let p = s[i * tp + c * CHUNK..][..CHUNK].as_mut_ptr();
                let e = exp16(_mm512_sub_ps(_mm512_loadu_ps(p), mx));
                _mm512_storeu_ps(p, e);
                sum = _mm512_add_ps(sum, e);
            }
            let mut l = [0f32; LANES];
            _mm512_storeu_ps(l.as_mut_ptr(), sum);
            inv[i] = _mm512_set1_ps(1.0 / lanes_sum(l));
        }
        let mut o = [[_mm512_setzero_ps(); 4]; R];
        for &c in live {
            for j in c * CHUNK..((c + 1) * CHUNK).min(t) {
                let v = &h.row(h.v_cache, h.v_new, g, j)[..64];
                let vs = [0, 16, 32, 48].map(|o| _mm512_loadu_ps(v[o..].as_ptr()));
                for (i, oi) in o.iter_mut().enumerate() {
                    let p = _mm512_mul_ps(_mm512_set1_ps(*s.get_unchecked(i * tp + j)), inv[i]);
                    for (ol, v) in oi.iter_mut().zip(&vs) {
                        *ol = _mm512_fmadd_ps(p, *v, *ol);
                    }
                }
            }
        }
        for (i, oi) in o.iter().enumerate() {
            for (l, ol) in oi.iter().enumerate() {
                _mm512_storeu_ps(acc[i * 64 + l * 16..][..16].as_mut_ptr(), *ol);
            }
        }
    }
}

/// Other targets: never reached (`simd` is false there).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
mod simd {
    pub(super) use super::plain_tile as plain_tile_avx2;

    pub(super) unsafe fn tile<const R: usize>(_: &super::TileIn, _: &mut [f32], _: &mut [f32]) {
        unreachable!("no vector attention on this target")
    }
}
