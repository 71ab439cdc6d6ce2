//! FiLM (Perez et al. 2018): per channel, `γ(c) · x + β(c)` with `γ = 1 + W_γ c`,
//! `β = W_β c`, both projections zero at start, so an untrained layer is the identity.

use candle_core::{Module, Result, Tensor};
use candle_nn::Linear;

use crate::params::{Init, Params};

/// `γ(c) · x + β(c)` per channel.
pub struct Film {
    gamma: Linear,
    beta: Linear,
}

impl Film {
    pub fn new(p: &mut Params, name: &str, cond: usize, channels: usize) -> Result<Film> {
        let lin = |p: &mut Params, part: &str| -> Result<Linear> {
            let w = p.get(
                &format!("{name}.{part}.weight"),
                &[channels, cond],
                Init::Zeros,
            )?;
            let b = p.get(&format!("{name}.{part}.bias"), &[channels], Init::Zeros)?;
            Ok(Linear::new(w, Some(b)))
        };
        Ok(Film {
            gamma: lin(p, "gamma")?,
            beta: lin(p, "beta")?,
        })
    }

    /// `x` is (B, C, H, W) or (B, C); `cond` is (B, D).
    pub fn forward(&self, x: &Tensor, cond: &Tensor) -> Result<Tensor> {
        let mut g = (self.gamma.forward(cond)? + 1.0)?;
        let mut b = self.beta.forward(cond)?;
        if x.rank() == 4 {
            g = g.unsqueeze(2)?.unsqueeze(3)?;
            b = b.unsqueeze(2)?.unsqueeze(3)?;
        }
        x.broadcast_mul(&g)?.broadcast_add(&b)
    }
}
