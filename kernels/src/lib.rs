//! Matrix products for the planner's forward on the GGUF's own quantised weights, in
//! integers: the weights as the file stores them (4-bit Q4_0 / Q4_1 or 8-bit Q8_0: small
//! integers with a scale, and for Q4_1 a minimum, per block of [`BLOCK`] inputs), the
//! activations per row and block in two bytes (a first byte and the rounding left over
//! in a second at 1/256 of its scale: about 1/65,000 of the block's largest value), and
//! the integer dot products run by AVX-512 VNNI (`vpdpbusd`: 64 byte products a lane
//! group) where the CPU has it. Nothing is rounded but the activations' second byte: the
//! 50-candidate step's log-probabilities stay within 0.004 of the f32 path's, the dev
//! suite's step tables within 0.02, in the same order (docs/PLANNER.md).
//!
//! Five paths, chosen at run time ([`Kernel::from_env`]):
//! - [`Kernel::Vnni`] where [`Kernel::detect`] finds AVX-512F/BW and VNNI: `avx512.rs`;
//! - [`Kernel::Avx2`] (`SAYZEN_KERNEL=avx2`, on CPUs with AVX2 and FMA): `avx2.rs`, the
//!   same integers by `vpmaddubsw` / `vpmaddwd` (bit for bit the portable path's
//!   results); no faster than f32 there, so not the default, but what scores a
//!   recording's integers again on such CPUs ([`Kernel::same_integers`]);
//! - [`Kernel::Neon`] on aarch64: `neon.rs`, the same integers by `sdot` where the CPU
//!   has `dotprod` (the default there), by `smull`/`saddlp` where not;
//! - [`Kernel::F32`] (every other CPU, or `SAYZEN_KERNEL=f32`): the weights dequantised
//!   to f32 and candle's f32 products (runtime-dispatched AVX2 / AVX-512 in the `gemm`
//!   crate): the portable path, and the reference the integers are measured against;
//! - [`Kernel::Int8Portable`] (`SAYZEN_KERNEL=int8-portable`): the same integers as the
//!   VNNI path in plain Rust (`portable.rs`); slow, the oracle the VNNI code is tested
//!   against.
//!
//! The product `x · W`, `x` (m, k) and `W` (k, n), `W[i, c] = d[b, c] · q[i, c] + mn[b, c]`
//! in block `b` of rows: with the activations `x[r, i] ≈ s[r, b] · (256 · a1 + a2)` (`a1`
//! the signed whole part, `a2` the fraction left in 256ths, both rounded to nearest and
//! stored as unsigned bytes `u = a + 128`, what `vpdpbusd` multiplies),
//! `(x · W)[r, c] = Σ_b d[b, c] · s[r, b] · (256 · (Σ_{i∈b} q[i, c] · u1 − 128 · Σ_{i∈b}
//! q[i, c]) + Σ_{i∈b} q[i, c] · u2 − 128 · Σ_{i∈b} q[i, c]) + mn[b, c] · Σ_{i∈b} x[r, i]`:
//! both bytes' offsets, `−128 · Σ q` each, the first's a byte up, are where the
//! second's sum starts (`−257 · 128 · Σ q`), and the first's starts at 0.

pub mod attention;
#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
mod avx2;
/// Other targets: no AVX2 kernels.
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
mod avx2 {
    /// No AVX2 here.
    pub(super) fn available() -> bool {
        false
    }
    /// Never called ([`available`] is false).
    pub(super) unsafe fn matmul(_: &super::QActs, _: &super::QMatrix, _: *mut f32) {
        unreachable!("no vector kernels on this target")
    }
}
#[cfg(all(target_arch = "x86_64", not(sayzen_no_simd)))]
mod avx512;
#[cfg(all(target_arch = "aarch64", not(sayzen_no_simd)))]
mod neon;
/// Other targets: no NEON kernels.
#[cfg(not(all(target_arch = "aarch64", not(sayzen_no_simd))))]
mod neon {
    /// No NEON here.
    pub(super) fn available() -> bool {
        false
    }
    /// No `dotprod` here.
    pub(super) fn has_dotprod() -> bool {
        false
    }
    /// Never called ([`available`] is false).
    pub(super) unsafe fn matmul(_: &super::QActs, _: &super::QMatrix, _: *mut f32) {
        unreachable!("no NEON kernels on this target")
    }
}
/// Other targets: no vector kernels ([`Kernel::detect`] gives f32).
#[cfg(not(all(target_arch = "x86_64", not(sayzen_no_simd))))]
#[path = "no_avx512.rs"]
mod avx512;
mod ggml;
pub mod ops;
mod panels;
mod portable;
pub mod softmax;

pub use ggml::{Part, Quant};

/// Rows of `W` (and columns of `x`) that share one scale: GGUF's block of 32.
pub const BLOCK: usize = 32;
/// Columns in one panel of the packed weights (one 512-bit vector of i32 lanes).
pub const PANEL: usize = 16;
/// The activation bytes' offset.
const OFFSET: i32 = 128;

/// Which products the forward runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// f32 throughout (candle's products on the dequantised weights).
    F32,
    /// The integer products in plain Rust (the oracle; slow).
    Int8Portable,
    /// The integer products with AVX-512 VNNI.
    Vnni,
    /// The integer products with AVX2 and FMA.
    Avx2,
    /// The integer products with aarch64 NEON (`sdot` where the CPU has `dotprod`).
    Neon,
}

impl Kernel {
    /// The fastest this CPU runs: [`Kernel::Vnni`] with AVX-512F, BW and VNNI,
    /// [`Kernel::Neon`] on aarch64 with `dotprod`, else [`Kernel::F32`] (on AVX2 alone the
    /// integers measure no faster than candle's f32 products: `avx2.rs`; without `sdot`
    /// an 8-bit product costs NEON three operations).
    pub fn detect() -> Kernel {
        if avx512::available() {
            Kernel::Vnni
        } else if neon::has_dotprod() {
            Kernel::Neon
        } else {
            Kernel::F32
        }
    }

    /// Whether this aarch64 CPU has `dotprod` ([`Kernel::Neon`]'s `sdot`); false elsewhere.
    pub fn neon_dotprod() -> bool {
        neon::has_dotprod()
    }

    /// Whether this CPU runs it.
    pub fn available(self) -> bool {
        match self {
            Kernel::F32 | Kernel::Int8Portable => true,
            Kernel::Vnni => avx512::available(),
            Kernel::Avx2 => avx2::available(),
            Kernel::Neon => neon::available(),
        }
    }

    /// The vector code the elementwise parts (attention, softmax, SiLU) run with it.
    pub fn lanes(self) -> Lanes {
        match self {
            Kernel::Vnni => Lanes::Avx512,
            Kernel::Avx2 if avx2::available() => Lanes::Avx2,
            _ => Lanes::Plain,
        }
    }

    /// The fastest that computes the same integers as `self` on this CPU (every integer
    /// kernel gives the same scores, bit for bit): to score again as a recording did.
    pub fn same_integers(self) -> Kernel {
        match self {
            Kernel::F32 => Kernel::F32,
            _ => [Kernel::Vnni, Kernel::Neon, Kernel::Avx2]
                .into_iter()
                .find(|k| k.available())
                .unwrap_or(Kernel::Int8Portable),
        }
    }

    /// The kernel a report's name names.
    pub fn from_name(name: &str) -> Option<Kernel> {
        [
            Kernel::F32,
            Kernel::Int8Portable,
            Kernel::Vnni,
            Kernel::Avx2,
            Kernel::Neon,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }

    /// `SAYZEN_KERNEL`: `f32`, `int8-portable`, `vnni`, `avx2` or `neon` (where the CPU has it;
    /// a report's name works too), or anything else (unset too) [`Kernel::detect`]'s
    /// choice.
    pub fn from_env() -> Kernel {
        let asked = std::env::var("SAYZEN_KERNEL").ok();
        let named = match asked.as_deref() {
            Some("vnni") => Some(Kernel::Vnni),
            Some("avx2") => Some(Kernel::Avx2),
            Some("neon") => Some(Kernel::Neon),
            Some(name) => Kernel::from_name(name),
            None => None,
        };
        match named {
            Some(k) if k.available() => k,
            _ => Kernel::detect(),
        }
    }

    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::F32 => "f32",
            Kernel::Int8Portable => "int8-portable",
            Kernel::Vnni => "int8-avx512-vnni",
            Kernel::Avx2 => "int8-avx2",
            Kernel::Neon => "int8-neon",
        }
    }

    /// Whether it runs the integer products.
    pub fn is_int8(self) -> bool {
        self != Kernel::F32
    }
}

/// Which elementwise vector code runs ([`Kernel::lanes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lanes {
    /// Plain Rust as built for the target.
    Plain,
    /// The plain code compiled for AVX2 and FMA (the same operations in the same order).
    Avx2,
    /// AVX-512F intrinsics (the same operations in the same order).
    Avx512,
}

/// The integers a [`QMatrix`] holds, for the AVX2 kernel's choice of products.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    /// Every one in 0..=15 (the 4-bit types).
    Nibbles,
    /// Every one in −127..=127.
    Signed,
    /// Some are −128 (run by the portable code on AVX2).
    Full,
}

/// A weight matrix `(k, n)` as small integers, packed in panels of [`PANEL`] columns:
/// panel `p` holds, for each group of four rows `4s..4s+4`, its 16 columns' four bytes
/// side by side (`q[p][s][j][t] = W[4s+t][16p+j]`), the layout `vpdpbusd` reads.
#[derive(Clone, Debug)]
pub struct QMatrix {
    /// Rows (inputs).
    pub k: usize,
    /// Columns (outputs).
    pub n: usize,
    q: Vec<i8>,
    /// `(k / BLOCK, n)`: each column's scale in each block.
    d: Vec<f32>,
    /// `(k / BLOCK, n)`: each column's minimum in each block; empty when every one is 0.
    mn: Vec<f32>,
    /// `(k / BLOCK, n)`: −257 · [`OFFSET`] · the block's sum of the column's integers:
    /// where the second byte's integer sum starts, so that the first's starts at 0 (both
    /// bytes' offsets, the first's a byte up).
    start: Vec<i32>,
    /// The integers it holds.
    range: Range,
}

/// Why a matrix cannot be run by the integer kernels.
#[derive(Debug, thiserror::Error)]
pub enum Unfit {
    /// Its shape.
    #[error("a ({k}, {n}) matrix does not fit the integer kernels (rows a multiple of {BLOCK}, columns of {PANEL})")]
    Shape {
        /// Rows.
        k: usize,
        /// Columns.
        n: usize,
    },
    /// Its storage.
    #[error("{0}")]
    Data(String),
}

impl QMatrix {
    /// Quantises `w`, row-major `(k, n)`, symmetrically to 8 bits (one scale per column
    /// and block): for weights that come as f32.
    pub fn new(w: &[f32], k: usize, n: usize) -> Result<QMatrix, Unfit> {
        if w.len() != k * n {
            return Err(Unfit::Shape { k, n });
        }
        let mut m = QMatrix::zeros(k, n, false)?;
        for c in 0..n {
            for b in 0..k / BLOCK {
                let rows = b * BLOCK..(b + 1) * BLOCK;
                let amax = rows
                    .clone()
                    .map(|i| w[i * n + c].abs())
                    .fold(0f32, f32::max);
                let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
                let q: Vec<i8> = rows
                    .map(|i| (w[i * n + c] / s).round().clamp(-127.0, 127.0) as i8)
                    .collect();
                m.set_block(b, c, &q, s, 0.0);
            }
        }
        Ok(m)
    }

    /// The columns of `parts` side by side, each as its GGUF blocks store it.
    pub fn from_parts(parts: &[Part]) -> Result<QMatrix, Unfit> {
        ggml::matrix(parts)
    }

    /// A `(k, n)` matrix of zeros to fill with [`QMatrix::set_block`].
    fn zeros(k: usize, n: usize, with_min: bool) -> Result<QMatrix, Unfit> {
        if k == 0 || n == 0 || !k.is_multiple_of(BLOCK) || !n.is_multiple_of(PANEL) {
            return Err(Unfit::Shape { k, n });
        }
        let kb = k / BLOCK;
        Ok(QMatrix {
            k,
            n,
            q: vec![0; k * n],
            d: vec![0.0; kb * n],
            mn: if with_min {
                vec![0.0; kb * n]
            } else {
                Vec::new()
            },
            start: vec![0; kb * n],
            range: Range::Nibbles,
        })
    }

    /// Sets column `c`'s block `b`: its [`BLOCK`] integers, scale and minimum.
    fn set_block(&mut self, b: usize, c: usize, q: &[i8], d: f32, mn: f32) {
        let mut sum = 0i32;
        for (t, &v) in q.iter().enumerate() {
            self.q[packed_index(self.k, b * BLOCK + t, c)] = v;
            sum += v as i32;
            self.range = match (self.range, v) {
                (_, -128) | (Range::Full, _) => Range::Full,
                (Range::Nibbles, 0..=15) => Range::Nibbles,
                _ => Range::Signed,
            };
        }
        let at = b * self.n + c;
        self.d[at] = d;
        self.start[at] = -257 * OFFSET * sum;
        if let Some(m) = self.mn.get_mut(at) {
            *m = mn;
        }
    }

    /// Bytes it holds.
    pub fn bytes(&self) -> usize {
        self.q.len() + 4 * (self.d.len() + self.mn.len() + self.start.len())
    }

    fn blocks(&self) -> usize {
        self.k / BLOCK
    }

    /// The integers it holds.
    pub fn range(&self) -> Range {
        self.range
    }
}

/// Where row `i`, column `c` of a `(k, n)` matrix lies in the packed panels.
fn packed_index(k: usize, i: usize, c: usize) -> usize {
    (c / PANEL) * k * PANEL + (i / 4) * 4 * PANEL + (c % PANEL) * 4 + i % 4
}

/// Activations `(m, k)` in two bytes per value, per row and block: `x ≈ s · (256 · a1 +
/// a2)`, stored `u = a + 128`.
pub struct QActs {
    m: usize,
    k: usize,
    u1: Vec<u8>,
    u2: Vec<u8>,
    /// `(m, k / BLOCK)`: `s`, the first byte's scale / 256.
    scale: Vec<f32>,
    /// `(m, k / BLOCK)`: the block's sum of `x` (for the weights' minimums).
    sum: Vec<f32>,
}

impl QActs {
    /// Splits `x`, row-major `(m, k)`; `k` a multiple of [`BLOCK`]. With AVX-512 (`simd`)
    /// the same bytes and scales come from vector code.
    pub fn new(x: &[f32], m: usize, k: usize, simd: bool) -> QActs {
        debug_assert!(k.is_multiple_of(BLOCK) && x.len() == m * k);
        let kb = k / BLOCK;
        // Filled a block at a time (not zeroed first).
        let (mut u1, mut u2) = (Vec::with_capacity(m * k), Vec::with_capacity(m * k));
        let mut scale = Vec::with_capacity(m * kb);
        let simd = simd && avx512::available();
        for xs in x.chunks_exact(BLOCK) {
            let (mut a, mut b) = ([0u8; BLOCK], [0u8; BLOCK]);
            let s = if simd {
                // SAFETY: the CPU has AVX-512F (checked above); the blocks are BLOCK long.
                unsafe { avx512::split_block(xs, &mut a, &mut b) }
            } else {
                split_block(xs, &mut a, &mut b)
            };
            scale.push(s / 256.0);
            u1.extend_from_slice(&a);
            u2.extend_from_slice(&b);
        }
        let sum = x.chunks_exact(BLOCK).map(|b| b.iter().sum()).collect();
        QActs {
            m,
            k,
            u1,
            u2,
            scale,
            sum,
        }
    }
}

/// One block of activations to two bytes each (`u1`, `u2`): the whole part and the
/// fraction left in 256ths, each rounded half to even (as the vector code's conversion
/// does); returns the first byte's scale.
fn split_block(xs: &[f32], u1: &mut [u8], u2: &mut [u8]) -> f32 {
    let amax = xs.iter().fold(0f32, |a, v| a.max(v.abs()));
    let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
    let inv = 1.0 / s;
    for ((v, o1), o2) in xs.iter().zip(u1).zip(u2) {
        let t = v * inv;
        let a1 = t.round_ties_even().clamp(-127.0, 127.0);
        let a2 = ((t - a1) * 256.0).round_ties_even().clamp(-128.0, 127.0);
        *o1 = (a1 as i32 + OFFSET) as u8;
        *o2 = (a2 as i32 + OFFSET) as u8;
    }
    s
}

/// Whether the vector code for the elementwise parts may run: AVX-512F on x86-64.
pub(crate) fn has_avx512f() -> bool {
    avx512::has_avx512f()
}

/// Threads the vector kernels split a large product over: `SAYZEN_THREADS`, else the
/// CPUs this process may run on (read once).
fn threads() -> usize {
    static N: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *N.get_or_init(|| {
        std::env::var("SAYZEN_THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    })
}

/// The threads the forward runs on when the products are split ([`threads`] ≥ 2), made
/// once; `None` for one thread.
fn pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        (threads() >= 2)
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads())
                    .thread_name(|i| format!("sayzen-llm-{i}"))
                    .build()
                    .ok()
            })
            .flatten()
    })
    .as_ref()
}

/// `f` on the forward's pool (in place when already on it, or with one thread), so that
/// a split product (`rayon::join`) runs one half on the calling thread and hands the
/// other to the pool's other thread, instead of waking two pool threads and sleeping
/// until both are done.
pub fn on_pool<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    match pool() {
        Some(pool) => pool.install(f),
        None => f(),
    }
}

/// The activations' bytes signed (`u − 128`), as the AVX2 and NEON products take them.
fn signed(mut a: QActs) -> QActs {
    for u in a.u1.iter_mut().chain(a.u2.iter_mut()) {
        *u ^= 0x80;
    }
    a
}

/// `x · W` for `x` row-major `(m, w.k)`: row-major `(m, w.n)`. `kernel` must be an
/// integer one ([`Kernel::F32`] runs the portable integers too).
pub fn matmul(x: &[f32], m: usize, w: &QMatrix, kernel: Kernel) -> Vec<f32> {
    let simd = kernel == Kernel::Vnni;
    let a = QActs::new(x, m, w.k, simd);
    // SAFETY (all three): the CPU has what each vector kernel needs (checked in the same
    // condition), the bytes are as each takes them (signed for AVX2 and NEON, and no
    // −128 in the matrix for AVX2), and the shapes are the ones `QMatrix` and
    // `QActs::new` checked and built.
    if kernel == Kernel::Neon && neon::available() {
        return unsafe { written(m * w.n, |out| neon::matmul(&signed(a), w, out)) };
    }
    if kernel == Kernel::Avx2 && w.range != Range::Full && avx2::available() {
        return unsafe { written(m * w.n, |out| avx2::matmul(&signed(a), w, out)) };
    }
    if simd && avx512::available() {
        return unsafe { written(m * w.n, |out| avx512::matmul(&a, w, out)) };
    }
    let mut out = vec![0f32; m * w.n];
    portable::matmul(&a, w, &mut out);
    out
}

/// `len` results from `fill`, which writes every one of them (so nothing is zeroed
/// first).
///
/// # Safety
/// `fill` writes all `len` values at the pointer it is given.
unsafe fn written(len: usize, fill: impl FnOnce(*mut f32)) -> Vec<f32> {
    let mut out = Vec::with_capacity(len);
    fill(out.as_mut_ptr());
    out.set_len(len);
    out
}

#[cfg(test)]
mod tests;
