//! The `tokens` variant's conditioning (token concatenation, RT-2 / Gato style, small):
//! the last conv block's 32×32 map cut into 8×8 patches of 4×4 cells, each patch one
//! token (its cells' features, flattened, projected; a learned position embedding), the
//! instruction's embedding projected into [`LANGUAGE_TOKENS`] tokens, and all of them
//! through a two-layer pre-norm transformer. The instruction tokens' outputs and the
//! image tokens' mean join the head's input; a readout over the image tokens is the
//! network's estimate of where the instruction's object is (the keypoint losses pull it
//! there, as for the other variants). The conv layers are not conditioned: language
//! meets the image only in the transformer.
//!
//! Our sentence encoder gives one pooled 384-d vector per instruction, not a token per
//! word, so the instruction's tokens are learned projections of that vector.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::Linear;

use super::layers::linear;
use crate::params::{Init, Params};

/// Tokens the instruction becomes.
pub const LANGUAGE_TOKENS: usize = 4;
/// Width of every token.
pub const WIDTH: usize = 64;
/// Attention heads.
const HEADS: usize = 4;
/// Cells per patch side.
const PATCH: usize = 4;
/// Transformer layers.
const LAYERS: usize = 2;

/// One pre-norm transformer layer.
struct Block {
    norm1: (Tensor, Tensor),
    qkv: Linear,
    out: Linear,
    norm2: (Tensor, Tensor),
    fc1: Linear,
    fc2: Linear,
}

/// Layer norm from plain ops (candle's fused one has no backward pass): `(1 + g)` and
/// `b` zero at start, so it starts as the plain normalisation.
fn layer_norm(x: &Tensor, (g, b): &(Tensor, Tensor)) -> Result<Tensor> {
    let mu = x.mean_keepdim(D::Minus1)?;
    let xc = x.broadcast_sub(&mu)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + 1e-5)?.sqrt()?)?
        .broadcast_mul(&(g + 1.0)?)?
        .broadcast_add(b)
}

fn norm(p: &mut Params, name: &str) -> Result<(Tensor, Tensor)> {
    Ok((
        p.get(&format!("{name}.gain"), &[WIDTH], Init::Zeros)?,
        p.get(&format!("{name}.bias"), &[WIDTH], Init::Zeros)?,
    ))
}

impl Block {
    fn new(p: &mut Params, name: &str) -> Result<Block> {
        Ok(Block {
            norm1: norm(p, &format!("{name}.norm1"))?,
            qkv: linear(p, &format!("{name}.qkv"), WIDTH, 3 * WIDTH)?,
            out: linear(p, &format!("{name}.out"), WIDTH, WIDTH)?,
            norm2: norm(p, &format!("{name}.norm2"))?,
            fc1: linear(p, &format!("{name}.fc1"), WIDTH, 2 * WIDTH)?,
            fc2: linear(p, &format!("{name}.fc2"), 2 * WIDTH, WIDTH)?,
        })
    }

    /// `x` (B, T, WIDTH) → the same.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, _) = x.dims3()?;
        let dh = WIDTH / HEADS;
        let qkv = self
            .qkv
            .forward(&layer_norm(x, &self.norm1)?)?
            .reshape((b, t, 3, HEADS, dh))?
            .permute([2, 0, 3, 1, 4])?; // (3, B, h, T, dh)
        let part = |i: usize| qkv.get(i)?.contiguous();
        let (q, k, v) = (part(0)?, part(1)?, part(2)?);
        let scores = (q.matmul(&k.t()?.contiguous()?)? * (1.0 / (dh as f64).sqrt()))?;
        // `softmax`, not `softmax_last_dim` (no backward pass there).
        let att = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let y = att
            .matmul(&v)?
            .transpose(1, 2)?
            .contiguous()?
            .reshape((b, t, WIDTH))?;
        let x = (x + self.out.forward(&y)?)?;
        let h = self.fc1.forward(&layer_norm(&x, &self.norm2)?)?.relu()?;
        x + self.fc2.forward(&h)?
    }
}

/// The token-concatenation conditioning of the `tokens` variant.
pub struct TokenMixer {
    patch: Linear,
    position: Tensor,
    language: Linear,
    blocks: Vec<Block>,
    readout: Linear,
    /// Patch centres (patches, 2) in [-1, 1].
    grid: Tensor,
    side: usize,
}

impl TokenMixer {
    /// Builds `tokens.*` for a `side`×`side` map of `channels` and a `cond`-wide
    /// instruction embedding.
    pub fn new(p: &mut Params, channels: usize, side: usize, cond: usize) -> Result<TokenMixer> {
        let patches = (side / PATCH) * (side / PATCH);
        let patch = linear(p, "tokens.patch", channels * PATCH * PATCH, WIDTH)?;
        let position = p.get("tokens.position", &[patches, WIDTH], Init::FanIn(WIDTH))?;
        let language = linear(p, "tokens.language", cond, LANGUAGE_TOKENS * WIDTH)?;
        let blocks = (0..LAYERS)
            .map(|i| Block::new(p, &format!("tokens.block{i}")))
            .collect::<Result<Vec<_>>>()?;
        let readout = linear(p, "tokens.readout", WIDTH, 1)?;
        let grid = Tensor::from_vec(
            super::layers::pixel_grid(side / PATCH),
            (patches, 2),
            p.device(),
        )?;
        Ok(TokenMixer {
            patch,
            position,
            language,
            blocks,
            readout,
            grid,
            side,
        })
    }

    /// Width of what joins the head's input: the instruction tokens' outputs, the image
    /// tokens' mean, the readout's expected position.
    pub fn features() -> usize {
        LANGUAGE_TOKENS * WIDTH + WIDTH + 2
    }

    /// `x` (B, C, side, side), `cond` (B, D) → features (B, [`TokenMixer::features`]),
    /// the expected object position (B, 2), and its log-probability over the map's cells
    /// (B, side²; each patch's spread evenly over its cells).
    pub fn forward(&self, x: &Tensor, cond: &Tensor) -> Result<(Tensor, Tensor, Tensor)> {
        let (b, c, h, w) = x.dims4()?;
        let (ph, pw) = (h / PATCH, w / PATCH);
        let patches = x
            .reshape((b, c, ph, PATCH, pw, PATCH))?
            .permute([0, 2, 4, 1, 3, 5])?
            .contiguous()?
            .reshape((b, ph * pw, c * PATCH * PATCH))?;
        let image = self
            .patch
            .forward(&patches)?
            .broadcast_add(&self.position)?;
        let words = self
            .language
            .forward(cond)?
            .reshape((b, LANGUAGE_TOKENS, WIDTH))?;
        let mut seq = Tensor::cat(&[&words, &image], 1)?;
        for block in &self.blocks {
            seq = block.forward(&seq)?;
        }
        let words = seq.narrow(1, 0, LANGUAGE_TOKENS)?.flatten_from(1)?;
        let image = seq.narrow(1, LANGUAGE_TOKENS, ph * pw)?;
        let logits = self.readout.forward(&image)?.squeeze(2)?; // (B, patches)
        let log_p = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
        let position = log_p.exp()?.matmul(&self.grid)?; // (B, 2)
                                                         // Each patch's log-probability spread over its PATCH² cells, row-major cells.
        let spread = (PATCH * PATCH) as f64;
        let log_map = log_p
            .reshape((b, ph, 1, pw, 1))?
            .broadcast_as((b, ph, PATCH, pw, PATCH))?
            .contiguous()?
            .reshape((b, self.side * self.side))?
            .affine(1.0, -spread.ln())?;
        let feats = Tensor::cat(&[&words, &image.mean(1)?, &position], 1)?;
        Ok((feats, position, log_map))
    }
}
