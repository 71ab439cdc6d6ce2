//! Reading a GGUF: its metadata checked into the model's sizes, its tensors into a
//! layer's weights, the rotary tables; and what a GGUF or the forward may lack.

use super::*;

/// What a GGUF or the forward's own state lacks (carried in candle's error).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A metadata key the model needs.
    #[error("no `{0}` in the metadata")]
    Missing(String),
    /// An integer forward on a layer whose integer weights were not built.
    #[error("layer {0} has no integer weights")]
    NoIntegerWeights(usize),
    /// A forward asked of the wrong kind of preparation.
    #[error("the forward was not prepared: no {0}")]
    Unprepared(&'static str),
    /// A tensor of a rank the model has no use for.
    #[error("`{name}`: a {rank}-dimensional tensor")]
    Rank {
        /// The tensor.
        name: String,
        /// Its number of dimensions.
        rank: usize,
    },
    /// A position past the model's context.
    #[error("position {last} is past the model's {max} positions")]
    PastPositions {
        /// The position asked for.
        last: usize,
        /// The model's positions.
        max: usize,
    },
    /// A forward of no tokens.
    #[error("no tokens to run")]
    NoTokens,
    /// The KV cache where the forward cannot read it in place.
    #[error("the cache is not {0}")]
    Cache(&'static str),
    /// A tree forward whose parents do not make a tree in order.
    #[error("tree of {nodes} nodes: {what}")]
    Tree {
        /// The nodes.
        nodes: usize,
        /// What is wrong.
        what: String,
    },
    /// A layer's tensors of other sizes than the metadata says.
    #[error("layer {layer}: {what} do not fit the metadata")]
    LayerShape {
        /// The layer.
        layer: usize,
        /// Which tensors.
        what: &'static str,
    },
    /// An architecture the forward does not have.
    #[error("architecture `{0}` is not supported (llama and gemma3 are)")]
    Architecture(String),
    /// Head counts or sizes the forward cannot split.
    #[error("unusable heads: {0}")]
    Heads(String),
    /// Two matrices whose inner sizes differ.
    #[error("product of ({m}, {k}) and ({k2}, {n})")]
    Product {
        /// Rows of the left.
        m: usize,
        /// Columns of the left.
        k: usize,
        /// Rows of the right.
        k2: usize,
        /// Columns of the right.
        n: usize,
    },
}

impl From<ModelError> for candle_core::Error {
    fn from(e: ModelError) -> Self {
        candle_core::Error::wrap(e)
    }
}

pub(super) fn md<'a>(
    c: &'a gguf_file::Content,
    k: &str,
) -> candle_core::Result<&'a gguf_file::Value> {
    c.metadata
        .get(k)
        .ok_or_else(|| ModelError::Missing(k.to_string()).into())
}

/// The sizes a layer's products must have.
pub(super) struct Shape {
    pub(super) d: usize,
    pub(super) n_head: usize,
    pub(super) n_kv: usize,
    pub(super) head_dim: usize,
    pub(super) gemma: bool,
}

/// Rotary tables `(positions, head_dim / 2)` for `base`.
pub(super) fn rotary(
    base: f32,
    head_dim: usize,
    positions: usize,
) -> candle_core::Result<(Tensor, Tensor)> {
    let dev = Device::Cpu;
    let theta: Vec<f32> = (0..head_dim)
        .step_by(2)
        .map(|i| 1.0 / base.powf(i as f32 / head_dim as f32))
        .collect();
    let theta = Tensor::new(theta.as_slice(), &dev)?.reshape((1, head_dim / 2))?;
    let pos = Tensor::arange(0u32, positions as u32, &dev)?
        .to_dtype(DType::F32)?
        .reshape((positions, 1))?;
    let angles = pos.broadcast_mul(&theta)?;
    Ok((angles.cos()?, angles.sin()?))
}

/// Matrices multiplied are stored (in, out): GGUF's (out, in) transposed.
pub(super) fn tr(w: Tensor) -> candle_core::Result<Tensor> {
    w.t()?.contiguous()
}

/// Layer `i`'s weights, each read by `read` (dequantised, and as stored).
pub(super) fn read_layer(
    read: &mut impl FnMut(&str) -> candle_core::Result<(Tensor, Raw)>,
    i: usize,
    s: &Shape,
) -> candle_core::Result<Layer> {
    let p = |name: &str| format!("blk.{i}.{name}.weight");
    // The attention's 1/√head_dim folded into the query weights (the rotary embedding is
    // linear, so scaling before it is scaling after; for SmolLM2's 64 it is 1/8, exact in
    // floating point); Gemma's into its query norm, which follows the product.
    let head_scale = 1.0 / (s.head_dim as f64).sqrt();
    let scale = if s.gemma { 1.0 } else { head_scale };
    let ((wq, mut rq), (wk, rk), (wv, rv)) = (
        read(&p("attn_q"))?,
        read(&p("attn_k"))?,
        read(&p("attn_v"))?,
    );
    rq.factor = scale as f32;
    let wqkv = Tensor::cat(&[&(tr(wq)? * scale)?, &tr(wk)?, &tr(wv)?], 1)?;
    let ((gate, rg), (up, ru)) = (read(&p("ffn_gate"))?, read(&p("ffn_up"))?);
    let gate = tr(gate)?;
    let ffn = gate.dim(1)?;
    let gate_up = Tensor::cat(&[&gate, &tr(up)?], 1)?;
    if wqkv.dims() != [s.d, (s.n_head + 2 * s.n_kv) * s.head_dim]
        || gate_up.dims() != [s.d, 2 * ffn]
    {
        return Err(ModelError::LayerShape {
            layer: i,
            what: "projection shapes",
        }
        .into());
    }
    let ((wo, ro), (down, rd)) = (read(&p("attn_output"))?, read(&p("ffn_down"))?);
    let gemma = match s.gemma {
        true => Some(GemmaLayer {
            q_norm: (read(&p("attn_q_norm"))?.0 * head_scale)?,
            k_norm: read(&p("attn_k_norm"))?.0,
            post_attn: read(&p("post_attention_norm"))?.0,
            post_ffn: read(&p("post_ffw_norm"))?.0,
            local: i % GEMMA_GLOBAL_EVERY != GEMMA_GLOBAL_EVERY - 1,
        }),
        false => None,
    };
    if let Some(g) = &gemma {
        if g.q_norm.dims() != [s.head_dim] || g.k_norm.dims() != [s.head_dim] {
            return Err(ModelError::LayerShape {
                layer: i,
                what: "query and key norms",
            }
            .into());
        }
    }
    Ok(Layer {
        attn_norm: read(&p("attn_norm"))?.0,
        wqkv,
        wo: tr(wo)?,
        ffn_norm: read(&p("ffn_norm"))?.0,
        gate_up,
        down: tr(down)?,
        ffn,
        raw: [vec![rq, rk, rv], vec![ro], vec![rg, ru], vec![rd]],
        q: None,
        lora: Default::default(),
        gemma,
    })
}

/// The model's sizes from the GGUF's metadata, checked.
pub(super) struct Hyper {
    pub(super) arch: String,
    pub(super) gemma: bool,
    pub(super) n_head: usize,
    pub(super) n_kv: usize,
    pub(super) n_layer: usize,
    pub(super) d: usize,
    pub(super) eps: f32,
    pub(super) base: f32,
    pub(super) head_dim: usize,
}

/// [`Hyper`] of `content`: llama or Gemma 3, heads that divide, a whole rotary embedding.
pub(super) fn hyper(content: &gguf_file::Content) -> candle_core::Result<Hyper> {
    let arch = md(content, "general.architecture")
        .and_then(|v| v.to_string().cloned())
        .unwrap_or_else(|_| "llama".into());
    let gemma = match arch.as_str() {
        "llama" => false,
        "gemma3" => true,
        a => return Err(ModelError::Architecture(a.to_string()).into()),
    };
    let key = |k: &str| format!("{arch}.{k}");
    let n_head = md(content, &key("attention.head_count"))?.to_u32()? as usize;
    let n_kv = md(content, &key("attention.head_count_kv"))?.to_u32()? as usize;
    let n_layer = md(content, &key("block_count"))?.to_u32()? as usize;
    let d = md(content, &key("embedding_length"))?.to_u32()? as usize;
    let eps = md(content, &key("attention.layer_norm_rms_epsilon"))?.to_f32()?;
    let base = md(content, &key("rope.freq_base"))
        .and_then(|v| v.to_f32())
        .unwrap_or(10_000.0);
    if n_head == 0 || n_kv == 0 || !n_head.is_multiple_of(n_kv) || !d.is_multiple_of(n_head) {
        let heads = format!("{n_head} heads, {n_kv} key/value heads");
        return Err(ModelError::Heads(heads).into());
    }
    // Gemma's heads are wider than d / n_head (270M: 4 of 256 in 640).
    let head_dim = match md(content, &key("attention.key_length")) {
        Ok(v) => v.to_u32()? as usize,
        Err(_) => d / n_head,
    };
    let rope_dim = match md(content, &key("rope.dimension_count")) {
        Ok(v) => v.to_u32()? as usize,
        Err(_) => head_dim,
    };
    if head_dim == 0 || !head_dim.is_multiple_of(2) {
        return Err(ModelError::Heads(format!("head size {head_dim}")).into());
    }
    if rope_dim != head_dim {
        let partial = format!("partial rotary embeddings ({rope_dim} of {head_dim})");
        return Err(ModelError::Heads(partial).into());
    }
    Ok(Hyper {
        arch,
        gemma,
        n_head,
        n_kv,
        n_layer,
        d,
        eps,
        base,
        head_dim,
    })
}
