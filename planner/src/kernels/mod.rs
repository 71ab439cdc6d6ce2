//! Matrix products for the planner's forward in 8-bit integers: the weights quantised
//! once (symmetric, one scale per column and block of [`BLOCK`] rows), the activations
//! per row and block as they come, and the integer dot products run by AVX-512 VNNI
//! (`vpdpbusd`: 64 byte products a lane group, four times f32 FMA's rate on this
//! machine) where the CPU has it.
//!
//! Three paths, chosen at run time ([`Kernel::from_env`]):
//! - [`Kernel::F32`], the default: no quantisation, candle's f32 products (runtime-
//!   dispatched AVX2 / AVX-512 in the `gemm` crate), on every CPU;
//! - [`Kernel::Vnni`] (`SAYZEN_KERNEL=vnni`, where [`Kernel::detect`] finds AVX-512F/BW
//!   and VNNI): [`avx512`]. Opt-in: measured on the 50-candidate step it is about 2.3×
//!   the f32 path's speed, but its log-probs are up to 0.78 away from f32's (0.23 among
//!   the five best) and the ranking of the 50 differs (the best is the same), outside the
//!   0.05 the planner's scores must keep (docs/BENCHMARKS.md);
//! - [`Kernel::Int8Portable`] (`SAYZEN_KERNEL=int8-portable`): the same integers in
//!   plain Rust ([`portable`]); slow, the oracle the VNNI path is tested against.
//!
//! The product `x · W` with `x` (m, k) and `W` (k, n) is, per block `b` of rows of `W`:
//! `Σ_b sx[r,b] · (sw[b,c] · Σ_{i∈b} ux[r,i]·qw[i,c] − corr[b,c])`, where `ux = qx + 128`
//! (the activations as unsigned bytes, what `vpdpbusd` multiplies) and
//! `corr[b,c] = 128 · sw[b,c] · Σ_{i∈b} qw[i,c]` removes the offset.

mod avx512;
mod portable;

/// Rows of `W` (and columns of `x`) that share one scale.
pub const BLOCK: usize = 32;
/// Columns in one panel of the packed weights (one 512-bit vector of i32 lanes).
pub const PANEL: usize = 16;

/// Which products the forward runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// f32 throughout (candle's products).
    F32,
    /// 8-bit products in plain Rust (the oracle; slow).
    Int8Portable,
    /// 8-bit products with AVX-512 VNNI.
    Vnni,
}

impl Kernel {
    /// The fastest this CPU runs: [`Kernel::Vnni`] with AVX-512F, BW and VNNI, else
    /// [`Kernel::F32`]. Not the default (see the module's note on accuracy).
    pub fn detect() -> Kernel {
        if avx512::available() {
            Kernel::Vnni
        } else {
            Kernel::F32
        }
    }

    /// `SAYZEN_KERNEL`: `vnni` ([`Kernel::detect`]'s choice: f32 on a CPU without
    /// VNNI), `int8-portable`, or anything else (unset too) [`Kernel::F32`].
    pub fn from_env() -> Kernel {
        match std::env::var("SAYZEN_KERNEL").ok().as_deref() {
            Some("vnni") => Kernel::detect(),
            Some("int8-portable") => Kernel::Int8Portable,
            _ => Kernel::F32,
        }
    }

    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::F32 => "f32",
            Kernel::Int8Portable => "int8-portable",
            Kernel::Vnni => "int8-avx512-vnni",
        }
    }

    /// Whether the weights are quantised for it.
    pub fn is_int8(self) -> bool {
        self != Kernel::F32
    }
}

/// A weight matrix `(k, n)` quantised to i8 and packed in panels of [`PANEL`] columns:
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
    scale: Vec<f32>,
    /// `(k / BLOCK, n)`: 128 · scale · the block's sum of the column's quantised values.
    corr: Vec<f32>,
}

/// Why a matrix cannot be quantised.
#[derive(Debug, thiserror::Error)]
#[error("a ({k}, {n}) matrix does not fit the 8-bit kernels (rows a multiple of {BLOCK}, columns of {PANEL})")]
pub struct Unfit {
    k: usize,
    n: usize,
}

impl QMatrix {
    /// Quantises `w`, row-major `(k, n)`.
    pub fn new(w: &[f32], k: usize, n: usize) -> Result<QMatrix, Unfit> {
        if k == 0
            || n == 0
            || !k.is_multiple_of(BLOCK)
            || !n.is_multiple_of(PANEL)
            || w.len() != k * n
        {
            return Err(Unfit { k, n });
        }
        let kb = k / BLOCK;
        let mut q = vec![0i8; k * n];
        let mut scale = vec![0f32; kb * n];
        let mut corr = vec![0f32; kb * n];
        for b in 0..kb {
            for c in 0..n {
                let rows = b * BLOCK..(b + 1) * BLOCK;
                let amax = rows
                    .clone()
                    .map(|i| w[i * n + c].abs())
                    .fold(0f32, f32::max);
                let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
                let mut sum = 0i32;
                for i in rows {
                    let v = (w[i * n + c] / s).round().clamp(-127.0, 127.0) as i8;
                    sum += v as i32;
                    q[packed_index(k, i, c)] = v;
                }
                scale[b * n + c] = s;
                corr[b * n + c] = 128.0 * s * sum as f32;
            }
        }
        Ok(QMatrix {
            k,
            n,
            q,
            scale,
            corr,
        })
    }

    /// Bytes it holds.
    pub fn bytes(&self) -> usize {
        self.q.len() + 4 * (self.scale.len() + self.corr.len())
    }

    fn blocks(&self) -> usize {
        self.k / BLOCK
    }
}

/// Where row `i`, column `c` of a `(k, n)` matrix lies in the packed panels.
fn packed_index(k: usize, i: usize, c: usize) -> usize {
    (c / PANEL) * k * PANEL + (i / 4) * 4 * PANEL + (c % PANEL) * 4 + i % 4
}

/// Activations `(m, k)` quantised per row and block: bytes `q + 128` and a scale per
/// block.
pub struct QActs {
    m: usize,
    k: usize,
    u: Vec<u8>,
    /// `(m, k / BLOCK)`.
    scale: Vec<f32>,
}

impl QActs {
    /// Quantises `x`, row-major `(m, k)`; `k` a multiple of [`BLOCK`]. With AVX-512
    /// (`simd`) the same bytes and scales come from vector code.
    pub fn new(x: &[f32], m: usize, k: usize, simd: bool) -> QActs {
        debug_assert!(k.is_multiple_of(BLOCK) && x.len() == m * k);
        let kb = k / BLOCK;
        let mut u = vec![0u8; m * k];
        let mut scale = vec![0f32; m * kb];
        let simd = simd && avx512::available();
        for (i, (xs, us)) in x
            .chunks_exact(BLOCK)
            .zip(u.chunks_exact_mut(BLOCK))
            .enumerate()
        {
            scale[i] = if simd {
                // SAFETY: the CPU has AVX-512F (checked above); both blocks are BLOCK
                // long.
                unsafe { avx512::quantize_block(xs, us) }
            } else {
                quantize_block(xs, us)
            };
        }
        QActs { m, k, u, scale }
    }
}

/// One block of activations to bytes `q + 128`, rounding half to even (as the vector
/// code's conversion does); returns its scale.
fn quantize_block(xs: &[f32], us: &mut [u8]) -> f32 {
    let amax = xs.iter().fold(0f32, |a, v| a.max(v.abs()));
    let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
    let inv = 1.0 / s;
    for (o, v) in us.iter_mut().zip(xs) {
        *o = ((v * inv).round_ties_even().clamp(-127.0, 127.0) as i32 + 128) as u8;
    }
    s
}

/// `x · W` for `x` row-major `(m, w.k)`: row-major `(m, w.n)`. `kernel` must be an int8
/// one ([`Kernel::F32`] runs the portable integers too).
pub fn matmul(x: &[f32], m: usize, w: &QMatrix, kernel: Kernel) -> Vec<f32> {
    let a = QActs::new(x, m, w.k, kernel == Kernel::Vnni);
    let mut out = vec![0f32; m * w.n];
    if kernel == Kernel::Vnni && avx512::available() {
        // SAFETY: the CPU has AVX-512F, BW and VNNI (checked just now), and the shapes
        // are the ones `QMatrix::new` and `QActs::new` checked and built.
        unsafe { avx512::matmul(&a, w, &mut out) }
    } else {
        portable::matmul(&a, w, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded matrix with a few values four times the rest (outliers a block's scale
    /// must absorb).
    fn matrix(rows: usize, cols: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..rows * cols)
            .map(|i| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let v = ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5;
                if i % 97 == 0 {
                    v * 4.0
                } else {
                    v
                }
            })
            .collect()
    }

    fn reference(x: &[f32], w: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut out = vec![0f32; m * n];
        for r in 0..m {
            for c in 0..n {
                out[r * n + c] = (0..k).map(|i| x[r * k + i] * w[i * n + c]).sum();
            }
        }
        out
    }

    #[test]
    fn the_integer_paths_agree_and_stay_near_f32() {
        // Every row tile (1–4 rows left over) and panel group (1–3 panels) is reached.
        for (m, k, n) in [(1, 32, 16), (7, 64, 48), (13, 96, 80), (4, 576, 112)] {
            let (x, w) = (matrix(m, k, 1), matrix(k, n, 2));
            let q = QMatrix::new(&w, k, n).unwrap();
            let exact = reference(&x, &w, m, k, n);
            let port = matmul(&x, m, &q, Kernel::Int8Portable);
            let scale = exact.iter().fold(0f32, |a, v| a.max(v.abs()));
            for (e, p) in exact.iter().zip(&port) {
                assert!((e - p).abs() <= 0.02 * scale, "({m},{k},{n}): {e} vs {p}");
            }
            if avx512::available() {
                let fast = matmul(&x, m, &q, Kernel::Vnni);
                for (p, f) in port.iter().zip(&fast) {
                    assert!(
                        (p - f).abs() <= 1e-5 * scale.max(1.0),
                        "({m},{k},{n}): {p} vs {f}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_vector_activation_quantiser_matches_the_plain_one_bit_for_bit() {
        if !avx512::available() {
            return;
        }
        // Random blocks, a zero block, and one whose values fall on halves (ties).
        let mut x = matrix(9, 32, 3);
        x.extend(std::iter::repeat_n(0.0, 32));
        x.extend((0..32).map(|i| (i as f32 - 16.5) * (127.0 / 15.5) / 2.0));
        let (plain, fast) = (QActs::new(&x, 11, 32, false), QActs::new(&x, 11, 32, true));
        assert_eq!(plain.u, fast.u);
        assert_eq!(plain.scale, fast.scale);
    }

    #[test]
    fn unfit_shapes_are_refused() {
        assert!(QMatrix::new(&[0.0; 33 * 16], 33, 16).is_err());
        assert!(QMatrix::new(&[0.0; 32 * 15], 32, 15).is_err());
        assert!(QMatrix::new(&[0.0; 10], 32, 16).is_err());
        let zero = QMatrix::new(&[0.0; 32 * 16], 32, 16).unwrap();
        assert_eq!(
            matmul(&[1.0; 32], 1, &zero, Kernel::Int8Portable),
            vec![0.0; 16]
        );
    }
}
