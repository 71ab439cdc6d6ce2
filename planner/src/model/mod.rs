//! A llama- or Gemma 3-architecture transformer for scoring: its products run on the GGUF's own
//! quantised blocks with the integer kernels where the CPU has them ([`crate::kernels`]),
//! else on the weights dequantised once to f32 (SmolLM2-135M: 540 MB) through candle's
//! f32 matrix products; two forwards:
//! - [`Weights::extend`]: tokens appended causally to a KV cache (the preamble, a step's
//!   prefix);
//! - [`Weights::tree`]: many continuations at once, as one flattened prefix tree after
//!   a cache. Each node attends to the cache, its ancestors and itself (a tree attention
//!   mask) at the position of its depth, so a forward over every internal node of the
//!   candidates' trie gives every candidate's next-token distributions in one batch.
//!
//! Why not candle's `quantized_llama`: it runs one sequence with a causal mask, so a
//! trie costs one forward per node; and its quantised products, chosen at compile time,
//! are slow without `-C target-cpu=native`, while candle's f32 products (the `gemm`
//! crate) pick their SIMD kernels at run time.

use std::sync::Arc;

use candle_core::quantized::{gguf_file, GgmlDType};
use candle_core::{DType, Device, Tensor, D};

use crate::kernels::{self, Kernel, Part, QMatrix, Quant, Unfit};

mod forward;
mod gguf;

pub use gguf::ModelError;
use gguf::{hyper, md, read_layer, rotary, tr, Hyper, Shape};

/// One transformer block's weights; the matrices are stored `(in, out)`, contiguous, so
/// that `x · W` needs no transposed copy. Products that read the same input are joined
/// into one matrix (fewer, larger products: at a step's 30–100 rows the cost of a
/// product is mostly its fixed overhead).
#[derive(Clone, Debug)]
pub(crate) struct Layer {
    pub(crate) attn_norm: Tensor,
    /// Query (pre-scaled by 1/√head_dim), key and value projections side by side:
    /// `(d, (n_head + 2·n_kv)·head_dim)`.
    pub(crate) wqkv: Tensor,
    pub(crate) wo: Tensor,
    pub(crate) ffn_norm: Tensor,
    /// Gate and up projections side by side: `(d, 2·ffn)`.
    pub(crate) gate_up: Tensor,
    pub(crate) down: Tensor,
    pub(crate) ffn: usize,
    /// The four products as the GGUF stores them, in the order above.
    raw: [Vec<Raw>; 4],
    /// The four products for an integer [`Kernel`] (none for f32).
    q: Option<Box<[QMatrix; 4]>>,
    /// Merged adapters' updates `(A, scale · B)` of the four products, for the integer
    /// kernels, which run the GGUF's weights as they are and add `x · A · (scale · B)`
    /// (the f32 products are updated in place).
    pub(crate) lora: [Option<(Tensor, Tensor)>; 4],
    /// Gemma 3's parts of the block.
    pub(crate) gemma: Option<GemmaLayer>,
}

/// What a Gemma 3 block has beyond a llama one.
#[derive(Clone, Debug)]
pub(crate) struct GemmaLayer {
    /// RMS norms of each query head (times the attention's 1/√head_dim) and key head,
    /// before the rotary embedding.
    pub(crate) q_norm: Tensor,
    pub(crate) k_norm: Tensor,
    /// RMS norms of the attention's and the feed-forward's outputs, before the residual.
    pub(crate) post_attn: Tensor,
    pub(crate) post_ffn: Tensor,
    /// A sliding-window layer (five in six), with the local rotary tables; else global.
    pub(crate) local: bool,
}

/// What a Gemma 3 model has beyond a llama one: the embeddings scaled by √d, local
/// layers that see only the last `window` positions with their own rotary base
/// (10 000; the global layers' is the GGUF's), GELU (tanh) in the feed-forward.
#[derive(Clone, Debug)]
pub(crate) struct Gemma {
    pub(crate) embed_scale: f64,
    pub(crate) window: usize,
    pub(crate) cos_local: Tensor,
    pub(crate) sin_local: Tensor,
}

impl Gemma {
    /// `mask` `(m, cache_len + m)` (row-major) with every key `window` or more positions
    /// behind its query masked too: cache row `j` is at position `j`, new token `j` at
    /// `positions[j]`.
    pub(crate) fn windowed(&self, mask: &mut [f32], cache_len: usize, positions: &[u32]) {
        let t = cache_len + positions.len();
        for (i, &q) in positions.iter().enumerate() {
            for j in 0..t {
                let k = match j < cache_len {
                    true => j,
                    false => positions[j - cache_len] as usize,
                };
                if q as usize >= k + self.window {
                    mask[i * t + j] = f32::NEG_INFINITY;
                }
            }
        }
    }
}

/// Gemma 3 layer `i` is global every sixth (llama.cpp's pattern for gemma3).
const GEMMA_GLOBAL_EVERY: usize = 6;

/// A GGUF matrix as stored, `n` rows of `k` (the outputs and inputs), its values
/// times `factor`.
#[derive(Clone, Debug)]
struct Raw {
    dtype: GgmlDType,
    data: Arc<[u8]>,
    n: usize,
    k: usize,
    factor: f32,
}

impl Raw {
    fn part(&self) -> Result<Part<'_>, Unfit> {
        let quant = match self.dtype {
            GgmlDType::Q4_0 => Quant::Q4_0,
            GgmlDType::Q4_1 => Quant::Q4_1,
            GgmlDType::Q8_0 => Quant::Q8_0,
            t => {
                return Err(Unfit::Data(format!(
                    "{t:?} weights (the integer kernels read Q4_0, Q4_1, Q8_0)"
                )))
            }
        };
        Ok(Part {
            quant,
            data: &self.data,
            n: self.n,
            k: self.k,
            factor: self.factor,
        })
    }
}

/// The parts side by side for the integer kernels.
fn quantised(parts: &[Raw]) -> Result<QMatrix, Unfit> {
    let parts: Vec<Part> = parts.iter().map(Raw::part).collect::<Result<_, _>>()?;
    QMatrix::from_parts(&parts)
}

/// The model's weights and shape.
#[derive(Clone, Debug)]
pub struct Weights {
    pub(crate) embed: Tensor,
    pub(crate) output: Tensor,
    pub(crate) norm: Tensor,
    pub(crate) layers: Vec<Layer>,
    pub(crate) n_head: usize,
    pub(crate) n_kv: usize,
    pub(crate) head_dim: usize,
    pub(crate) eps: f32,
    pub(crate) neox: bool,
    pub(crate) cos: Tensor,
    pub(crate) sin: Tensor,
    /// Gemma 3's parts (none: llama).
    pub(crate) gemma: Option<Gemma>,
    /// Positions the rotary tables cover.
    pub max_positions: usize,
    /// Vocabulary size.
    pub vocab: usize,
    /// Which products the forward runs ([`Weights::set_kernel`]).
    kernel: Kernel,
    /// The output head as stored, and for an integer kernel.
    raw_output: Raw,
    qoutput: Option<QMatrix>,
}

/// The keys and values of the tokens run so far, per layer: `(1, n_kv, len, head_dim)`.
/// Cloning shares the tensors.
#[derive(Clone, Debug, Default)]
pub struct Cache {
    k: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Tokens in it.
    pub len: usize,
}

impl Weights {
    /// Reads and dequantises a llama or Gemma 3 GGUF's weights.
    pub fn from_gguf<R: std::io::Read + std::io::Seek>(
        content: &gguf_file::Content,
        reader: &mut R,
        max_positions: usize,
    ) -> candle_core::Result<Weights> {
        let dev = Device::Cpu;
        let Hyper {
            arch,
            gemma,
            n_head,
            n_kv,
            n_layer,
            d,
            eps,
            base,
            head_dim,
        } = hyper(content)?;
        let key = |k: &str| format!("{arch}.{k}");
        // A tensor dequantised, and as stored (candle's dims: (out, in) for a matrix).
        let mut read = |name: &str| -> candle_core::Result<(Tensor, Raw)> {
            let q = content.tensor(reader, name, &dev)?;
            let (n, k) = match q.shape().dims() {
                [n, k] => (*n, *k),
                [k] => (1, *k),
                d => {
                    return Err(ModelError::Rank {
                        name: name.to_string(),
                        rank: d.len(),
                    }
                    .into())
                }
            };
            let raw = Raw {
                dtype: q.dtype(),
                data: Arc::from(q.data()?.as_ref()),
                n,
                k,
                factor: 1.0,
            };
            Ok((q.dequantize(&dev)?, raw))
        };
        let (embed, raw_embed) = read("token_embd.weight")?;
        let (output, raw_output) = match content.tensor_infos.contains_key("output.weight") {
            true => {
                let (w, raw) = read("output.weight")?;
                (tr(w)?, raw)
            }
            // Tied: the embedding, transposed.
            false => (tr(embed.clone())?, raw_embed),
        };
        let norm = read("output_norm.weight")?.0;
        let shape = Shape {
            d,
            n_head,
            n_kv,
            head_dim,
            gemma,
        };
        let layers = (0..n_layer)
            .map(|i| read_layer(&mut read, i, &shape))
            .collect::<candle_core::Result<Vec<Layer>>>()?;
        let vocab = embed.dim(0)?;
        let (cos, sin) = rotary(base, head_dim, max_positions)?;
        let gemma = match gemma {
            true => {
                let window = md(content, &key("attention.sliding_window"))?.to_u32()? as usize;
                let (cos_local, sin_local) = rotary(10_000.0, head_dim, max_positions)?;
                Some(Gemma {
                    embed_scale: (d as f64).sqrt(),
                    window: window.max(1),
                    cos_local,
                    sin_local,
                })
            }
            false => None,
        };
        Ok(Weights {
            embed,
            output,
            norm,
            layers,
            n_head,
            n_kv,
            head_dim,
            eps,
            // llama GGUFs store Q and K permuted for interleaved pairs; Gemma's rotate
            // the halves.
            neox: gemma.is_some(),
            cos,
            sin,
            gemma,
            max_positions,
            vocab,
            kernel: Kernel::F32,
            raw_output,
            qoutput: None,
        })
    }

    /// Runs the forward's products with `kernel` from now on; returns the kernel that
    /// runs: [`Kernel::F32`], and why, when the GGUF's weights are of a type the integer
    /// kernels do not read.
    pub fn set_kernel(&mut self, kernel: Kernel) -> (Kernel, Option<String>) {
        self.kernel = Kernel::F32;
        self.qoutput = None;
        for l in &mut self.layers {
            l.q = None;
        }
        if !kernel.is_int8() {
            return (Kernel::F32, None);
        }
        if self.gemma.is_some() {
            let why = "Gemma 3 runs the f32 products (the integer layer is llama's)";
            return (Kernel::F32, Some(why.into()));
        }
        let built = (|| -> Result<_, Unfit> {
            let layers: Vec<[QMatrix; 4]> = (self.layers.iter())
                .map(|l| -> Result<[QMatrix; 4], Unfit> {
                    let [a, b, c, d] = &l.raw;
                    Ok([quantised(a)?, quantised(b)?, quantised(c)?, quantised(d)?])
                })
                .collect::<Result<_, _>>()?;
            Ok((layers, quantised(std::slice::from_ref(&self.raw_output))?))
        })();
        match built {
            Ok((layers, output)) => {
                for (l, q) in self.layers.iter_mut().zip(layers) {
                    l.q = Some(Box::new(q));
                }
                self.qoutput = Some(output);
                self.kernel = kernel;
                (kernel, None)
            }
            Err(why) => (Kernel::F32, Some(why.to_string())),
        }
    }

    /// The kernel the forward runs.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// An empty cache.
    pub fn empty(&self) -> Cache {
        Cache::default()
    }

    /// Log-probabilities of the next token after each of `rows` of `hidden`, `(rows, vocab)`.
    fn log_probs(&self, hidden: &Tensor, rows: &[u32]) -> candle_core::Result<Vec<Vec<f32>>> {
        if rows.is_empty() {
            return Ok(Vec::new());
        }
        let idx = Tensor::new(rows, &Device::Cpu)?;
        let h = hidden.index_select(&idx, 0)?;
        let Some(q) = &self.qoutput else {
            let logits = h.matmul(&self.output)?;
            return candle_nn::ops::log_softmax(&logits, D::Minus1)?.to_vec2::<f32>();
        };
        // The integer kernels' logits stay a plain vector: one pass for each row's
        // log-sum-exp, one to write its log-probabilities.
        let logits = kernels::matmul(
            &h.flatten_all()?.to_vec1::<f32>()?,
            rows.len(),
            q,
            self.kernel,
        );
        Ok(kernels::softmax::log_softmax_rows(
            &logits,
            q.n,
            self.kernel.lanes(),
        ))
    }

    fn check_positions(&self, last: usize) -> candle_core::Result<()> {
        if last >= self.max_positions {
            return Err(ModelError::PastPositions {
                last,
                max: self.max_positions,
            }
            .into());
        }
        Ok(())
    }

    /// Appends `tokens` to `cache` causally; returns the longer cache and the
    /// log-probabilities of the token after the last one.
    pub fn extend(&self, cache: &Cache, tokens: &[u32]) -> candle_core::Result<(Cache, Vec<f32>)> {
        let m = tokens.len();
        if m == 0 {
            return Err(ModelError::NoTokens.into());
        }
        let t0 = cache.len;
        self.check_positions(t0 + m - 1)?;
        let positions: Vec<u32> = (t0..t0 + m).map(|p| p as u32).collect();
        let mut mask = vec![0f32; m * (t0 + m)];
        for i in 0..m {
            for j in i + 1..m {
                mask[i * (t0 + m) + t0 + j] = f32::NEG_INFINITY;
            }
        }
        let mask = Tensor::from_vec(mask, (m, t0 + m), &Device::Cpu)?;
        let (hidden, ks, vs) = self.forward(cache, tokens, &positions, &mask)?;
        let cat = |old: &[Tensor], new: Vec<Tensor>| -> candle_core::Result<Vec<Tensor>> {
            if old.is_empty() {
                return Ok(new);
            }
            old.iter()
                .zip(new)
                .map(|(o, n)| Tensor::cat(&[o, &n], 2))
                .collect()
        };
        let next = self
            .log_probs(&hidden, &[m as u32 - 1])?
            .pop()
            .unwrap_or_default();
        Ok((
            Cache {
                k: cat(&cache.k, ks)?,
                v: cat(&cache.v, vs)?,
                len: t0 + m,
            },
            next,
        ))
    }

    /// Runs a prefix tree after `cache`: node `i` is token `tokens[i]` whose parent is
    /// `parent[i]` (`None`: it follows the cache directly; parents come before their
    /// children). Returns, for each node of `wanted`, the log-probabilities of the token
    /// after it.
    pub fn tree(
        &self,
        cache: &Cache,
        tokens: &[u32],
        parent: &[Option<usize>],
        wanted: &[usize],
    ) -> candle_core::Result<Vec<Vec<f32>>> {
        let m = tokens.len();
        if m == 0 {
            return Ok(Vec::new());
        }
        if parent.len() != m {
            let what = format!("{} parents", parent.len());
            return Err(ModelError::Tree { nodes: m, what }.into());
        }
        let t0 = cache.len;
        let mut depth = vec![0usize; m];
        let mut mask = vec![f32::NEG_INFINITY; m * (t0 + m)];
        for i in 0..m {
            let row = &mut mask[i * (t0 + m)..(i + 1) * (t0 + m)];
            row[..t0].fill(0.0);
            row[t0 + i] = 0.0;
            let mut p = parent[i];
            if let Some(q) = p {
                if q >= i {
                    let what = format!("node {i}'s parent {q} does not come before it");
                    return Err(ModelError::Tree { nodes: m, what }.into());
                }
                depth[i] = depth[q] + 1;
            }
            while let Some(q) = p {
                row[t0 + q] = 0.0;
                p = parent[q];
            }
        }
        let last = t0 + depth.iter().copied().max().unwrap_or(0);
        self.check_positions(last)?;
        let positions: Vec<u32> = depth.iter().map(|d| (t0 + d) as u32).collect();
        let mask = Tensor::from_vec(mask, (m, t0 + m), &Device::Cpu)?;
        if let Some(&w) = wanted.iter().find(|&&w| w >= m) {
            let what = format!("node {w} wanted");
            return Err(ModelError::Tree { nodes: m, what }.into());
        }
        let (hidden, _, _) = self.forward(cache, tokens, &positions, &mask)?;
        let rows: Vec<u32> = wanted.iter().map(|&w| w as u32).collect();
        self.log_probs(&hidden, &rows)
    }
}
