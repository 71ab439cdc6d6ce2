//! The walk both vector kernels share: the result in tiles of rows × panels, the
//! panels as the outer loop (a panel's weights stay in cache while every row tile passes
//! over it), split in two halves of panels over the forward's pool when the product is
//! large.

use super::{QActs, QMatrix, BLOCK, PANEL};

/// What one tile reads and writes.
pub(super) struct Tile {
    /// The tile's first and second activation bytes (row stride `k`).
    pub x1: *const u8,
    pub x2: *const u8,
    /// Its rows' block scales and sums (row stride `kb`).
    pub sx: *const f32,
    pub sum: *const f32,
    /// Its first panel (panel stride `16 · k`).
    pub w: *const i8,
    /// Its first column's scales, minimums (null: none) and sums' starts (block stride
    /// `n`; the starts are for the unsigned bytes of the VNNI path).
    pub d: *const f32,
    pub mn: *const f32,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub start: *const i32,
    /// Its first result (row stride `n`).
    pub out: *mut f32,
    pub k: usize,
    pub n: usize,
}

/// The result, shared by the threads that write disjoint columns of it.
#[derive(Clone, Copy)]
pub(super) struct Out(pub *mut f32);
// SAFETY: each thread writes only its own panels' columns (see `walk`).
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// `out = a · w` by tiles of at most `rows` rows × `panels` panels, each run by `tile`
/// (given the tile, its rows and panels); every one of the `a.m · w.n` results is
/// written by exactly one tile.
///
/// # Safety
/// `a` and `w` as [`QActs::new`] and [`QMatrix`] built them, `a.k == w.k`, `out` valid
/// for `a.m * w.n` writes, and `tile` sound for every tile it is given (it writes only
/// that tile's results).
pub(super) unsafe fn walk(
    a: &QActs,
    w: &QMatrix,
    out: *mut f32,
    (rows, panels): (usize, usize),
    tile: &(dyn Fn(&Tile, usize, usize) + Sync),
) {
    let total = w.n / PANEL;
    let out = Out(out);
    // SAFETY (all three): as this function's; the halves write disjoint columns.
    let range =
        |r: std::ops::Range<usize>| unsafe { panel_range(a, w, out, r, (rows, panels), tile) };
    if super::threads() < 2 || total < 4 || a.m * w.k * w.n < 1 << 20 {
        return range(0..total);
    }
    // Two halves of the panels (an even count each where it can), on the forward's pool.
    let half = (total / 2 + 1) & !1;
    super::on_pool(|| rayon::join(|| range(0..half), || range(half..total)));
}

/// The panels `range` of `out = a · w`.
unsafe fn panel_range(
    a: &QActs,
    w: &QMatrix,
    out: Out,
    range: std::ops::Range<usize>,
    (max_rows, max_panels): (usize, usize),
    tile: &(dyn Fn(&Tile, usize, usize) + Sync),
) {
    let (k, n, m) = (w.k, w.n, a.m);
    let mut p = range.start;
    while p < range.end {
        let v = (range.end - p).min(max_panels);
        let mut r = 0;
        while r < m {
            let rows = (m - r).min(max_rows);
            let t = Tile {
                x1: a.u1.as_ptr().add(r * k),
                x2: a.u2.as_ptr().add(r * k),
                sx: a.scale.as_ptr().add(r * (k / BLOCK)),
                sum: a.sum.as_ptr().add(r * (k / BLOCK)),
                w: w.q.as_ptr().add(p * k * PANEL),
                d: w.d.as_ptr().add(p * PANEL),
                mn: match w.mn.is_empty() {
                    true => std::ptr::null(),
                    false => w.mn.as_ptr().add(p * PANEL),
                },
                start: w.start.as_ptr().add(p * PANEL),
                out: out.0.add(r * n + p * PANEL),
                k,
                n,
            };
            tile(&t, rows, v);
            r += rows;
        }
        p += v;
    }
}
