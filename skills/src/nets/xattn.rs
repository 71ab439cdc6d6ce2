//! The 4-head cross-attention of the `xattn` variant: the instruction embedding is the
//! query of an attention over the 32×32 visual tokens.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::Linear;

use super::layers::linear;
use crate::params::Params;

/// The 4-head cross-attention of the `xattn` variant.
pub struct CrossAttention {
    query: Linear,
    key: Linear,
    heads: usize,
    dim: usize,
}

impl CrossAttention {
    /// Builds `xattn.query` and `xattn.key`: `heads` heads of width `dim` from a
    /// `cond`-wide query onto `channels`-wide tokens.
    pub fn new(
        p: &mut Params,
        cond: usize,
        channels: usize,
        heads: usize,
        dim: usize,
    ) -> Result<CrossAttention> {
        Ok(CrossAttention {
            query: linear(p, "xattn.query", cond, heads * dim)?,
            key: linear(p, "xattn.key", channels, heads * dim)?,
            heads,
            dim,
        })
    }

    /// `tokens` (B, N, C), `cond` (B, D), `grid` (N, 2) → (B, heads·(C + 2)), and head
    /// 0's log-attention (B, N).
    pub fn forward(
        &self,
        tokens: &Tensor,
        cond: &Tensor,
        grid: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let (b, n, _) = tokens.dims3()?;
        let q = self
            .query
            .forward(cond)?
            .reshape((b, self.heads, self.dim))?; // (B, h, d)
        let k = self
            .key
            .forward(tokens)?
            .reshape((b, n, self.heads, self.dim))?
            .transpose(1, 2)?
            .contiguous()?; // (B, h, N, d)
        let scores = k
            .matmul(&q.unsqueeze(3)?)?
            .squeeze(3)?
            .affine(1.0 / (self.dim as f64).sqrt(), 0.0)?
            .contiguous()?; // (B, h, N)
        let att = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let log_map = candle_nn::ops::log_softmax(&scores.narrow(1, 0, 1)?.squeeze(1)?, D::Minus1)?;
        let values = att.matmul(tokens)?; // (B, h, C)
        let pos = att.broadcast_matmul(grid)?; // (B, h, 2)
        Ok((Tensor::cat(&[values, pos], 2)?.flatten_from(1)?, log_map))
    }
}
