//! The small layers the networks share: linear and conv constructors, the spatial
//! softmax that turns feature maps into keypoints, the pixel grid it reads positions on.

use candle_core::{Result, Tensor, D};
use candle_nn::Linear;

use crate::conv::Conv;
use crate::params::{Init, Params};

/// A linear layer `name` (`.weight`, `.bias`), fan-in initialised.
pub fn linear(p: &mut Params, name: &str, inp: usize, out: usize) -> Result<Linear> {
    let w = p.get(&format!("{name}.weight"), &[out, inp], Init::FanIn(inp))?;
    let b = p.get(&format!("{name}.bias"), &[out], Init::FanIn(inp))?;
    Ok(Linear::new(w, Some(b)))
}

/// A convolution `name` with a `k`×`k` kernel, fan-in initialised.
pub fn conv(
    p: &mut Params,
    name: &str,
    inp: usize,
    out: usize,
    k: usize,
    stride: usize,
) -> Result<Conv> {
    let fan_in = inp * k * k;
    let w = p.get(
        &format!("{name}.weight"),
        &[out, inp, k, k],
        Init::FanIn(fan_in),
    )?;
    let b = p.get(&format!("{name}.bias"), &[out], Init::FanIn(fan_in))?;
    Conv::new(w, b, stride)
}

/// Softmax over each channel's pixels, then the expected (x, y) in [-1, 1]: (B, C, H, W)
/// to (B, 2C); also channel 0's log-probabilities over the pixels (B, H·W).
pub fn spatial_softmax(
    x: &Tensor,
    grid: &Tensor,
    temperature: &Tensor,
) -> Result<(Tensor, Tensor)> {
    let (b, c, h, w) = x.dims4()?;
    let logits = x.reshape((b, c, h * w))?.broadcast_mul(temperature)?;
    // `softmax`, not `softmax_last_dim`: the latter is a fused kernel without a backward
    // pass, and gradient would silently stop here (it did: the image went unlearned).
    let probs = candle_nn::ops::softmax(&logits, D::Minus1)?;
    let log_map = candle_nn::ops::log_softmax(&logits.narrow(1, 0, 1)?.squeeze(1)?, D::Minus1)?;
    // grid: (H·W, 2) → (B, C, 2)
    Ok((probs.broadcast_matmul(grid)?.reshape((b, 2 * c))?, log_map))
}

/// Pixel centres of a `side`×`side` map in [-1, 1], row-major, (x, y) each: x to the
/// right, y down the image.
pub fn pixel_grid(side: usize) -> Vec<f32> {
    let mut g = Vec::with_capacity(side * side * 2);
    for row in 0..side {
        for col in 0..side {
            g.push((col as f32 + 0.5) / side as f32 * 2.0 - 1.0);
            g.push((row as f32 + 0.5) / side as f32 * 2.0 - 1.0);
        }
    }
    g
}
