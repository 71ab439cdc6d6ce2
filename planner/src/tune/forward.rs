//! The model's forward for training: the same computation as [`Weights`]' own forward,
//! written in differentiable operations, with a low-rank adapter (LoRA) added to each
//! layer's four products, over a packed batch (several sequences side by side, each
//! attending only to itself through the mask).
//!
//! The base weights stay frozen: their products go through [`Frozen`], whose backward
//! gives the input's gradient only (candle's own matmul would also compute the frozen
//! matrix's, a third more work and a 540 MB gradient per step).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, Device, Layout, Shape, Tensor, Var, D};

use crate::model::Weights;

/// `x · W` for a frozen `W`: the backward passes the gradient to `x` alone.
struct Frozen;

impl CustomOp2 for Frozen {
    fn name(&self) -> &'static str {
        "frozen-matmul"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (m, k) = l1.shape().dims2()?;
        let (k2, n) = l2.shape().dims2()?;
        if k != k2 {
            return Err(crate::model::ModelError::Product { m, k, k2, n }.into());
        }
        Ok((s1.matmul(s2, (1, m, n, k), l1, l2)?, Shape::from((m, n))))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        Ok((Some(grad.matmul(&w.t()?)?), None))
    }
}

/// `x · W` with `W` frozen.
pub(crate) fn frozen(x: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op2(w, Frozen)
}

/// One low-rank update `A · B`, `(in, r) · (r, out)`.
pub(crate) struct Lora {
    pub(crate) a: Var,
    pub(crate) b: Var,
}

/// A layer's adapters, in [`crate::adapter::TARGETS`] order.
pub(crate) type LayerLora = [Lora; 4];

/// A packed batch: `tokens` at `positions`, `mask` `(m, m)` (0 allowed, −∞ not), and the
/// rows whose next token is scored with the token they should predict.
pub(crate) struct Packed {
    pub(crate) tokens: Vec<u32>,
    pub(crate) positions: Vec<u32>,
    pub(crate) mask: Vec<f32>,
    pub(crate) rows: Vec<u32>,
    pub(crate) targets: Vec<u32>,
    /// The shared head's length: rows `0..head`.
    pub(crate) head: usize,
    /// Each sequence's first row and length, after the head.
    pub(crate) segments: Vec<(usize, usize)>,
    /// How the attention is computed.
    pub(crate) attention: Attention,
}

/// How a packed batch's attention is computed; both give the same values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Attention {
    /// Block by block: the head, then each sequence against the head and itself (the
    /// default).
    #[default]
    Blocks,
    /// The whole batch as one block under its mask, every masked-out product computed
    /// too: the reference the blocks are measured and tested against.
    Dense,
}

/// A run of a packed batch's rows: the first and how many.
type Rows = (usize, usize);

/// One block of the batch's attention: the query rows `rows` attend to the key rows
/// `keys` (the head for the head itself; the head and the sequence for a sequence),
/// under `mask`, the `(rep · rows, keys)` part of the batch's mask for each query head
/// of a key head. Everything outside the blocks is −∞ in the batch's mask, so
/// attending block by block is the batch's attention without its masked-out products
/// (a batch of six 100-token sequences does a sixth of the work).
pub(super) struct Block {
    rows: Rows,
    keys: Vec<Rows>,
    mask: Tensor,
}

impl Block {
    /// The blocks of `batch`, their masks taken from `mask` (`(m, m)`, row-major).
    pub(super) fn all(batch: &Packed, mask: &[f32], rep: usize) -> candle_core::Result<Vec<Block>> {
        let m = batch.tokens.len();
        let head = (0, batch.head);
        let blocks: Vec<(Rows, Vec<Rows>)> = match batch.attention {
            Attention::Dense => vec![((0, m), vec![(0, m)])],
            Attention::Blocks => (batch.head > 0)
                .then(|| (head, vec![head]))
                .into_iter()
                .chain(batch.segments.iter().map(|&seg| {
                    let keys = if batch.head > 0 {
                        vec![head, seg]
                    } else {
                        vec![seg]
                    };
                    (seg, keys)
                }))
                .collect(),
        };
        blocks
            .into_iter()
            .map(|(rows, keys)| {
                let width: usize = keys.iter().map(|k| k.1).sum();
                let mut part = Vec::with_capacity(rows.1 * width);
                for r in rows.0..rows.0 + rows.1 {
                    for &(k0, kn) in &keys {
                        part.extend_from_slice(&mask[r * m + k0..r * m + k0 + kn]);
                    }
                }
                let part = Tensor::from_vec(part, (rows.1, width), &Device::Cpu)?;
                let mask = Tensor::cat(&vec![&part; rep], 0)?;
                Ok(Block { rows, keys, mask })
            })
            .collect()
    }

    /// This block's attention output `(1, n_head, rows, hd)` from `q` `(1, n_head, m,
    /// hd)` and `k`, `v` `(1, n_kv, m, hd)`.
    pub(super) fn attend(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        rep: usize,
    ) -> candle_core::Result<Tensor> {
        let (_, n_head, _, hd) = q.dims4()?;
        let n_kv = n_head / rep;
        let (r0, rn) = self.rows;
        let q = q.narrow(2, r0, rn)?.reshape((1, n_kv, rep * rn, hd))?;
        let pick = |t: &Tensor| -> candle_core::Result<Tensor> {
            let parts = self
                .keys
                .iter()
                .map(|&(k0, kn)| t.narrow(2, k0, kn))
                .collect::<candle_core::Result<Vec<_>>>()?;
            Tensor::cat(&parts, 2)?.contiguous()
        };
        let (k, v) = (pick(k)?, pick(v)?);
        let att = q.matmul(&k.t()?)?.broadcast_add(&self.mask)?;
        let att = candle_nn::ops::softmax(&att, D::Minus1)?;
        att.matmul(&v)?.reshape((1, n_head, rn, hd))
    }
}

fn rms(x: &Tensor, w: &Tensor, eps: f32) -> candle_core::Result<Tensor> {
    let ms = x.sqr()?.mean_keepdim(D::Minus1)?;
    x.broadcast_div(&(ms + eps as f64)?.sqrt()?)?
        .broadcast_mul(w)
}

/// The interleaved rotary embedding (pairs `2i`, `2i+1`), as candle's `rope_i`, of
/// `x` `(1, h, m, hd)` with `cos`, `sin` `(m, hd/2)`.
fn rope(x: &Tensor, cos: &Tensor, sin: &Tensor) -> candle_core::Result<Tensor> {
    let (b, h, m, hd) = x.dims4()?;
    let x = x.reshape((b, h, m, hd / 2, 2))?;
    let x0 = x.narrow(4, 0, 1)?;
    let x1 = x.narrow(4, 1, 1)?;
    let c = cos.reshape((1, 1, m, hd / 2, 1))?;
    let s = sin.reshape((1, 1, m, hd / 2, 1))?;
    let r0 = (x0.broadcast_mul(&c)? - x1.broadcast_mul(&s)?)?;
    let r1 = (x0.broadcast_mul(&s)? + x1.broadcast_mul(&c)?)?;
    Tensor::cat(&[r0, r1], 4)?.reshape((b, h, m, hd))
}

/// The rotary embedding that turns halves (pairs `i`, `i + hd/2`), as candle's `rope`:
/// Gemma's.
fn rope_neox(x: &Tensor, cos: &Tensor, sin: &Tensor) -> candle_core::Result<Tensor> {
    let (_, _, m, hd) = x.dims4()?;
    let x0 = x.narrow(3, 0, hd / 2)?;
    let x1 = x.narrow(3, hd / 2, hd / 2)?;
    let c = cos.reshape((1, 1, m, hd / 2))?;
    let s = sin.reshape((1, 1, m, hd / 2))?;
    let r0 = (x0.broadcast_mul(&c)? - x1.broadcast_mul(&s)?)?;
    let r1 = (x0.broadcast_mul(&s)? + x1.broadcast_mul(&c)?)?;
    Tensor::cat(&[r0, r1], 3)
}

/// `x · W`, plus `scale · (x · A) · B` when there is an adapter.
fn lin(x: &Tensor, w: &Tensor, lora: Option<&Lora>, scale: f64) -> candle_core::Result<Tensor> {
    let y = frozen(x, w)?;
    match lora {
        Some(l) => y + (x.matmul(l.a.as_tensor())?.matmul(l.b.as_tensor())? * scale)?,
        None => Ok(y),
    }
}

/// The adapters of the layers from `first` on (none: the base model), each update
/// scaled by `scale`.
#[derive(Clone, Copy)]
pub(crate) struct Adapted<'a> {
    pub(crate) layers: &'a [LayerLora],
    pub(crate) first: usize,
    pub(crate) scale: f64,
}

/// The final hidden states `(m, d)` of a packed batch with `ad`'s adapters. Layers
/// below the first adapted one need no gradient, so the backward stops there.
pub(crate) fn hidden(w: &Weights, ad: Adapted, batch: &Packed) -> candle_core::Result<Tensor> {
    let scale = ad.scale;
    let dev = Device::Cpu;
    let m = batch.tokens.len();
    let ids = Tensor::new(batch.tokens.as_slice(), &dev)?;
    let pos = Tensor::new(batch.positions.as_slice(), &dev)?;
    let mut x = w.embed.index_select(&ids, 0)?;
    let cos = w.cos.index_select(&pos, 0)?;
    let sin = w.sin.index_select(&pos, 0)?;
    let rep = w.n_head / w.n_kv;
    let (hd, nq, nkv) = (w.head_dim, w.n_head * w.head_dim, w.n_kv * w.head_dim);
    let blocks = Block::all(batch, &batch.mask, rep)?;
    // Gemma: the embeddings times √d; the local layers' rotary tables and window.
    let mut local = None;
    if let Some(g) = &w.gemma {
        x = (x * g.embed_scale)?;
        let mut windowed = batch.mask.clone();
        g.windowed(&mut windowed, 0, &batch.positions);
        local = Some((
            g.cos_local.index_select(&pos, 0)?,
            g.sin_local.index_select(&pos, 0)?,
            Block::all(batch, &windowed, rep)?,
        ));
    }
    for (i, l) in w.layers.iter().enumerate() {
        let a = i.checked_sub(ad.first).and_then(|j| ad.layers.get(j));
        let h = rms(&x, &l.attn_norm, w.eps)?;
        let qkv = lin(&h, &l.wqkv, a.map(|a| &a[0]), scale)?;
        let (mut q, mut k) = (qkv.narrow(1, 0, nq)?, qkv.narrow(1, nq, nkv)?);
        if let Some(g) = &l.gemma {
            q = rms(&q.reshape((m * w.n_head, hd))?, &g.q_norm, w.eps)?.reshape((m, nq))?;
            k = rms(&k.reshape((m * w.n_kv, hd))?, &g.k_norm, w.eps)?.reshape((m, nkv))?;
        }
        let q = q
            .reshape((1, m, w.n_head, hd))?
            .transpose(1, 2)?
            .contiguous()?;
        let k = k
            .reshape((1, m, w.n_kv, hd))?
            .transpose(1, 2)?
            .contiguous()?;
        let v = qkv
            .narrow(1, nq + nkv, nkv)?
            .reshape((1, m, w.n_kv, hd))?
            .transpose(1, 2)?
            .contiguous()?;
        let (cos, sin, blocks) = match (&l.gemma, &local) {
            (Some(g), Some((c, s, lb))) if g.local => (c, s, lb),
            _ => (&cos, &sin, &blocks),
        };
        let turn = if w.neox { rope_neox } else { rope };
        let q = turn(&q, cos, sin)?;
        let k = turn(&k, cos, sin)?;
        let ys = blocks
            .iter()
            .map(|b| b.attend(&q, &k, &v, rep))
            .collect::<candle_core::Result<Vec<_>>>()?;
        let y = Tensor::cat(&ys, 2)?.transpose(1, 2)?.reshape((m, nq))?;
        let mut y = lin(&y, &l.wo, a.map(|a| &a[1]), scale)?;
        if let Some(g) = &l.gemma {
            y = rms(&y, &g.post_attn, w.eps)?;
        }
        x = (x + y)?;
        let h = rms(&x, &l.ffn_norm, w.eps)?;
        let gu = lin(&h, &l.gate_up, a.map(|a| &a[2]), scale)?;
        let gate = gu.narrow(1, 0, l.ffn)?;
        let g = match l.gemma {
            Some(_) => gate.gelu()?,
            None => gate.silu()?,
        };
        let u = gu.narrow(1, l.ffn, l.ffn)?;
        let mut f = lin(&(g * u)?, &l.down, a.map(|a| &a[3]), scale)?;
        if let Some(g) = &l.gemma {
            f = rms(&f, &g.post_ffn, w.eps)?;
        }
        x = (x + f)?;
    }
    rms(&x, &w.norm, w.eps)
}

/// The mean cross-entropy of the batch's targets (nats per token).
pub(crate) fn loss(w: &Weights, ad: Adapted, batch: &Packed) -> candle_core::Result<Tensor> {
    let dev = Device::Cpu;
    let h = hidden(w, ad, batch)?;
    let rows = Tensor::new(batch.rows.as_slice(), &dev)?;
    let logits = frozen(&h.index_select(&rows, 0)?, &w.output)?;
    let targets = Tensor::new(batch.targets.as_slice(), &dev)?;
    candle_nn::loss::cross_entropy(&logits, &targets)
}
