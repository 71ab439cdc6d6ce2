//! GGUF's quantised blocks read into a [`QMatrix`]: Q4_0, Q4_1 and Q8_0, the types of
//! the planner's model (SmolLM2's products are Q4_1, its embedding Q8_0).

use super::{QMatrix, Unfit, BLOCK};

/// How a GGUF tensor's blocks store its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quant {
    /// 4-bit integers 0–15 minus 8, times the block's f16 scale.
    Q4_0,
    /// 4-bit integers 0–15 times the block's f16 scale, plus its f16 minimum.
    Q4_1,
    /// 8-bit signed integers times the block's f16 scale.
    Q8_0,
}

impl Quant {
    /// Bytes per block of [`BLOCK`] values.
    fn block_bytes(self) -> usize {
        match self {
            Quant::Q4_0 => 18,
            Quant::Q4_1 => 20,
            Quant::Q8_0 => 34,
        }
    }

    /// Whether its values have a minimum to add.
    fn has_min(self) -> bool {
        self != Quant::Q8_0
    }
}

/// One GGUF matrix: `n` rows (the outputs) of `k` values (the inputs, in blocks), its
/// values multiplied by `factor` (exactly, for a power of two).
#[derive(Clone, Copy, Debug)]
pub struct Part<'a> {
    /// The block type.
    pub quant: Quant,
    /// The blocks, row after row.
    pub data: &'a [u8],
    /// Rows (outputs).
    pub n: usize,
    /// Values a row (inputs).
    pub k: usize,
    /// A factor on every value.
    pub factor: f32,
}

fn f16(lo: u8, hi: u8) -> f32 {
    half::f16::from_bits(u16::from_le_bytes([lo, hi])).to_f32()
}

/// The parts' rows as the columns of one `(k, Σ n)` matrix, side by side in order.
pub(super) fn matrix(parts: &[Part]) -> Result<QMatrix, Unfit> {
    let k = parts.first().map_or(0, |p| p.k);
    if parts.iter().any(|p| p.k != k) {
        return Err(Unfit::Data("parts of different widths".into()));
    }
    let n = parts.iter().map(|p| p.n).sum();
    let mut m = QMatrix::zeros(k, n, parts.iter().any(|p| p.quant.has_min()))?;
    let kb = k / BLOCK;
    let mut first = 0;
    for p in parts {
        let bb = p.quant.block_bytes();
        if p.data.len() != p.n * kb * bb {
            return Err(Unfit::Data(format!(
                "{} bytes for a ({}, {k}) {:?} matrix",
                p.data.len(),
                p.n,
                p.quant
            )));
        }
        let mut q = [0i8; BLOCK];
        for (i, blk) in p.data.chunks_exact(bb).enumerate() {
            let (c, b) = (i / kb, i % kb);
            let d = f16(blk[0], blk[1]) * p.factor;
            let nibbles = |q: &mut [i8; BLOCK], at: usize| {
                for j in 0..BLOCK / 2 {
                    q[j] = (blk[at + j] & 15) as i8;
                    q[j + BLOCK / 2] = (blk[at + j] >> 4) as i8;
                }
            };
            let mn = match p.quant {
                Quant::Q4_0 => {
                    nibbles(&mut q, 2);
                    -8.0 * d
                }
                Quant::Q4_1 => {
                    nibbles(&mut q, 4);
                    f16(blk[2], blk[3]) * p.factor
                }
                Quant::Q8_0 => {
                    for (o, &v) in q.iter_mut().zip(&blk[2..]) {
                        *o = v as i8;
                    }
                    0.0
                }
            };
            m.set_block(b, first + c, &q, d, mn);
        }
        first += p.n;
    }
    Ok(m)
}
