//! The forward: embeddings, the layers (attention with a tree mask over the cache, the
//! gated feed-forward), the final norm. Two copies of the layer: candle's tensors with
//! the f32 products, and plain vectors with the integer kernels' products, their own
//! attention ([`kernels::attention`]) and elementwise code ([`kernels::ops`]), which skip
//! candle's per-op overhead and copies.

use candle_core::{Device, Tensor};

use super::{Cache, Layer, ModelError, Weights};
use crate::kernels::{self, ops, QMatrix};

impl Weights {
    /// The rotary embedding at the positions whose tables are `cos`, `sin` (rows of
    /// [`Weights::cos`], [`Weights::sin`], selected once per forward).
    fn rope(&self, x: &Tensor, cos: &Tensor, sin: &Tensor) -> candle_core::Result<Tensor> {
        let x = x.contiguous()?;
        if self.neox {
            candle_nn::rotary_emb::rope(&x, cos, sin)
        } else {
            candle_nn::rotary_emb::rope_i(&x, cos, sin)
        }
    }

    /// Runs `tokens` at `positions` after `cache`; `mask` is `(m, cache.len + m)`,
    /// 0 where attention is allowed and −∞ where not. Returns the final hidden states
    /// `(m, d)` and the new tokens' keys and values per layer.
    pub(super) fn forward(
        &self,
        cache: &Cache,
        tokens: &[u32],
        positions: &[u32],
        mask: &Tensor,
    ) -> candle_core::Result<(Tensor, Vec<Tensor>, Vec<Tensor>)> {
        // Every product's split runs from one pool thread (`kernels::on_pool`).
        kernels::on_pool(|| self.forward_here(cache, tokens, positions, mask))
    }

    fn forward_here(
        &self,
        cache: &Cache,
        tokens: &[u32],
        positions: &[u32],
        mask: &Tensor,
    ) -> candle_core::Result<(Tensor, Vec<Tensor>, Vec<Tensor>)> {
        let dev = Device::Cpu;
        let m = tokens.len();
        let ids = Tensor::new(tokens, &dev)?;
        let pos = Tensor::new(positions, &dev)?;
        let mut x = self.embed.index_select(&ids, 0)?;
        let rep = self.n_head / self.n_kv;
        let (cos, sin) = (
            self.cos.index_select(&pos, 0)?,
            self.sin.index_select(&pos, 0)?,
        );
        let int = self.kernel.is_int8();
        let mut local = None;
        if let Some(g) = &self.gemma {
            x = (x * g.embed_scale)?;
            let tables = (
                g.cos_local.index_select(&pos, 0)?,
                g.sin_local.index_select(&pos, 0)?,
            );
            // The local layers' mask: the forward's, with keys out of the window masked.
            let window_mask = match positions.iter().any(|&p| p as usize >= g.window) {
                false => mask.clone(),
                true => {
                    let mut w = mask.flatten_all()?.to_vec1::<f32>()?;
                    g.windowed(&mut w, cache.len, positions);
                    Tensor::from_vec(w, (m, cache.len + m), &dev)?
                }
            };
            let window_mask = match rep {
                1 => window_mask,
                _ => Tensor::cat(&vec![&window_mask; rep], 0)?,
            };
            local = Some(Local {
                cos: tables.0,
                sin: tables.1,
                mask: window_mask,
            });
        }
        let at = At {
            cache,
            // Grouped-query attention without copying keys and values per query head:
            // the `rep` query heads of one key/value head are stacked as `rep·m` rows of
            // one product, so the mask is stacked `rep` times too (once per forward).
            mask: match (int, rep) {
                (true, _) => None,
                (false, 1) => Some(mask.clone()),
                (false, _) => Some(Tensor::cat(&vec![mask; rep], 0)?),
            },
            plain: match int {
                true => {
                    let flat = mask.flatten_all()?.to_vec1::<f32>()?;
                    Some(Plain {
                        live: kernels::attention::live_chunks(&flat, cache.len + m),
                        mask: flat,
                        cos: cos.flatten_all()?.to_vec1::<f32>()?,
                        sin: sin.flatten_all()?.to_vec1::<f32>()?,
                    })
                }
                false => None,
            },
            cos,
            sin,
            local,
            m,
        };
        let (mut ks, mut vs) = (Vec::new(), Vec::new());
        let x = if self.kernel.is_int8() {
            let mut x = x.flatten_all()?.to_vec1::<f32>()?;
            for (i, l) in self.layers.iter().enumerate() {
                let q = l.q.as_deref().ok_or_else(|| {
                    candle_core::Error::from(super::ModelError::NoIntegerWeights(i))
                })?;
                x = self.layer_int(x, l, q, i, &at, (&mut ks, &mut vs))?;
            }
            Tensor::from_vec(x, (m, self.embed.dim(1)?), &dev)?
        } else {
            let mut x = x;
            for (i, l) in self.layers.iter().enumerate() {
                x = self.layer_f32(&x, l, i, &at, (&mut ks, &mut vs))?;
            }
            x
        };
        let x = candle_nn::ops::rms_norm(&x, &self.norm, self.eps)?;
        Ok((x, ks, vs))
    }

    /// Attention of layer `i` given its `(m, q | k | v)` projections: `(m, n_head ·
    /// head_dim)`; the new keys and values are pushed.
    fn attention(
        &self,
        qkv: &Tensor,
        i: usize,
        at: &At,
        (ks, vs): (&mut Vec<Tensor>, &mut Vec<Tensor>),
    ) -> candle_core::Result<Tensor> {
        let (m, hd, rep) = (at.m, self.head_dim, self.n_head / self.n_kv);
        let (nq, nkv) = (self.n_head * hd, self.n_kv * hd);
        let mut q = qkv.narrow(1, 0, nq)?;
        let mut k = qkv.narrow(1, nq, nkv)?;
        let gemma = self.layers[i].gemma.as_ref();
        if let Some(g) = gemma {
            // Each head's own RMS norm (the query's times 1/√head_dim).
            let per_head = |x: &Tensor, w: &Tensor, heads: usize| {
                candle_nn::ops::rms_norm(&x.contiguous()?.reshape((m * heads, hd))?, w, self.eps)?
                    .reshape((m, heads * hd))
            };
            q = per_head(&q, &g.q_norm, self.n_head)?;
            k = per_head(&k, &g.k_norm, self.n_kv)?;
        }
        let q = q.reshape((1, m, self.n_head, hd))?.transpose(1, 2)?;
        let k = k.reshape((1, m, self.n_kv, hd))?.transpose(1, 2)?;
        let (cos, sin, mask) = match (gemma, &at.local) {
            (Some(g), Some(l)) if g.local => (&l.cos, &l.sin, Some(&l.mask)),
            _ => (&at.cos, &at.sin, at.mask.as_ref()),
        };
        let v = qkv
            .narrow(1, nq + nkv, nkv)?
            .reshape((1, m, self.n_kv, hd))?
            .transpose(1, 2)?
            .contiguous()?;
        // (1, n_head, m, hd) contiguous: heads h = g·rep + r, so this is
        // (1, n_kv, rep·m, hd) with no copy.
        let q = self
            .rope(&q, cos, sin)?
            .reshape((1, self.n_kv, rep * m, hd))?;
        let k = self.rope(&k, cos, sin)?;
        let (k_all, v_all) = match (at.cache.k.get(i), at.cache.v.get(i)) {
            (Some(kc), Some(vc)) => (Tensor::cat(&[kc, &k], 2)?, Tensor::cat(&[vc, &v], 2)?),
            _ => (k.clone(), v.clone()),
        };
        ks.push(k);
        vs.push(v);
        let mask = mask.ok_or(super::ModelError::Unprepared("stacked mask"))?;
        let att = q.matmul(&k_all.t()?)?.broadcast_add(mask)?;
        let att = candle_nn::ops::softmax_last_dim(&att)?;
        att.matmul(&v_all)?
            .reshape((1, self.n_head, m, hd))?
            .transpose(1, 2)?
            .reshape((m, nq))
    }

    /// [`Weights::attention`] for the integer path, from and to plain vectors: the heads
    /// split out of `qkv` with their rotary embedding in one pass (no transposed copies),
    /// then [`kernels::attention::attend`] against the cache read where it lies; `(m,
    /// n_head · head_dim)` row-major.
    fn attention_int(
        &self,
        qkv: &[f32],
        i: usize,
        at: &At,
        (ks, vs): (&mut Vec<Tensor>, &mut Vec<Tensor>),
    ) -> candle_core::Result<Vec<f32>> {
        let (m, hd, rep) = (at.m, self.head_dim, self.n_head / self.n_kv);
        let (nq, nkv, half) = (self.n_head * hd, self.n_kv * hd, hd / 2);
        let plain = at
            .plain
            .as_ref()
            .ok_or(super::ModelError::Unprepared("plain rotary tables or mask"))?;
        let (cos, sin) = (&plain.cos, &plain.sin);
        let width = nq + 2 * nkv;
        let (mut q, mut k) = (vec![0f32; nq * m], vec![0f32; nkv * m]);
        let mut v = vec![0f32; nkv * m];
        for (r, row) in qkv.chunks_exact(width).enumerate() {
            let (c, s) = (
                &cos[r * half..(r + 1) * half],
                &sin[r * half..(r + 1) * half],
            );
            // Head h's row r at (h, r): heads h = g·rep + j, so q is (n_kv, rep·m, hd).
            for h in 0..self.n_head {
                let out = &mut q[(h * m + r) * hd..][..hd];
                rope_row(&row[h * hd..(h + 1) * hd], c, s, self.neox, out);
            }
            for g in 0..self.n_kv {
                let at_g = (g * m + r) * hd;
                rope_row(
                    &row[nq + g * hd..][..hd],
                    c,
                    s,
                    self.neox,
                    &mut k[at_g..at_g + hd],
                );
                v[at_g..at_g + hd].copy_from_slice(&row[nq + nkv + g * hd..][..hd]);
            }
        }
        let empty = Tensor::zeros((1, self.n_kv, 0, hd), candle_core::DType::F32, &Device::Cpu)?;
        let (kc, vc) = match (at.cache.k.get(i), at.cache.v.get(i)) {
            (Some(kc), Some(vc)) => (kc, vc),
            _ => (&empty, &empty),
        };
        let out = with_f32(kc, |k_cache| {
            with_f32(vc, |v_cache| {
                kernels::attention::attend(
                    &kernels::attention::Heads {
                        q: &q,
                        k_cache,
                        v_cache,
                        k_new: &k,
                        v_new: &v,
                        mask: &plain.mask,
                        live: &plain.live,
                        m,
                        t0: at.cache.len,
                        n_kv: self.n_kv,
                        rep,
                        hd,
                    },
                    self.kernel.lanes(),
                )
            })
        })??;
        let dev = Device::Cpu;
        ks.push(Tensor::from_vec(k, (1, self.n_kv, m, hd), &dev)?);
        vs.push(Tensor::from_vec(v, (1, self.n_kv, m, hd), &dev)?);
        Ok(out)
    }

    /// Layer `i` with candle's tensors and f32 products.
    fn layer_f32(
        &self,
        x: &Tensor,
        l: &Layer,
        i: usize,
        at: &At,
        kv: (&mut Vec<Tensor>, &mut Vec<Tensor>),
    ) -> candle_core::Result<Tensor> {
        let rms = |x: &Tensor, w: &Tensor| candle_nn::ops::rms_norm(x, w, self.eps);
        let h = rms(x, &l.attn_norm)?;
        let y = self.attention(&h.matmul(&l.wqkv)?, i, at, kv)?;
        let mut y = y.matmul(&l.wo)?;
        if let Some(g) = &l.gemma {
            y = rms(&y, &g.post_attn)?;
        }
        let x = (x + y)?;
        let h = rms(&x, &l.ffn_norm)?;
        let gu = h.matmul(&l.gate_up)?;
        let gate = gu.narrow(1, 0, l.ffn)?;
        let g = match l.gemma {
            Some(_) => gate.gelu()?,
            None => candle_nn::ops::silu(&gate)?,
        };
        let u = gu.narrow(1, l.ffn, l.ffn)?;
        let mut f = (g * u)?.matmul(&l.down)?;
        if let Some(g) = &l.gemma {
            f = rms(&f, &g.post_ffn)?;
        }
        x + f
    }

    /// Layer `i` on plain vectors with the integer kernels' products `q` (and an
    /// adapter's updates beside them) and its own attention ([`kernels::attention`]).
    fn layer_int(
        &self,
        mut x: Vec<f32>,
        l: &Layer,
        q: &[QMatrix; 4],
        i: usize,
        at: &At,
        kv: (&mut Vec<Tensor>, &mut Vec<Tensor>),
    ) -> candle_core::Result<Vec<f32>> {
        let m = at.m;
        let h = ops::rms_norm(&x, &l.attn_norm.to_vec1::<f32>()?, self.eps);
        let qkv = self.mm_int(&h, m, &q[0], l.lora[0].as_ref())?;
        let y = self.attention_int(&qkv, i, at, kv)?;
        ops::add_into(&mut x, &self.mm_int(&y, m, &q[1], l.lora[1].as_ref())?);
        let h = ops::rms_norm(&x, &l.ffn_norm.to_vec1::<f32>()?, self.eps);
        let gu = self.mm_int(&h, m, &q[2], l.lora[2].as_ref())?;
        let act = ops::silu_mul(&gu, l.ffn, self.kernel.lanes());
        ops::add_into(&mut x, &self.mm_int(&act, m, &q[3], l.lora[3].as_ref())?);
        Ok(x)
    }

    /// `x · W` with the integer kernel, `x` `(m, W.k)`, plus an adapter's `x · A · (s·B)`.
    fn mm_int(
        &self,
        x: &[f32],
        m: usize,
        q: &QMatrix,
        lora: Option<&(Tensor, Tensor)>,
    ) -> candle_core::Result<Vec<f32>> {
        let mut out = kernels::matmul(x, m, q, self.kernel);
        if let Some((a, sb)) = lora {
            let xt = Tensor::from_slice(x, (m, q.k), &Device::Cpu)?;
            let up = xt.matmul(a)?.matmul(sb)?.flatten_all()?.to_vec1::<f32>()?;
            ops::add_into(&mut out, &up);
        }
        Ok(out)
    }
}

/// The rotary embedding of one head's row `x`: pairs `2j, 2j+1` (interleaved, as
/// candle's `rope_i`) or, `neox`, `j, j + hd/2` (as candle's `rope`), turned by `cos[j]`,
/// `sin[j]`.
fn rope_row(x: &[f32], cos: &[f32], sin: &[f32], neox: bool, out: &mut [f32]) {
    let half = cos.len();
    for (j, (c, s)) in cos.iter().zip(sin).enumerate() {
        let (i1, i2) = if neox {
            (j, j + half)
        } else {
            (2 * j, 2 * j + 1)
        };
        let (a, b) = (x[i1], x[i2]);
        out[i1] = a * c - b * s;
        out[i2] = a * s + b * c;
    }
}

/// `f` on a contiguous CPU tensor's f32 values where they lie (the cache's keys and
/// values, read without a copy).
fn with_f32<T>(t: &Tensor, f: impl FnOnce(&[f32]) -> T) -> candle_core::Result<T> {
    let (storage, layout) = t.storage_and_layout();
    let candle_core::Storage::Cpu(cpu) = &*storage else {
        return Err(ModelError::Cache("on the CPU").into());
    };
    let Some((a, b)) = layout.contiguous_offsets() else {
        return Err(ModelError::Cache("contiguous").into());
    };
    Ok(f(&cpu.as_slice::<f32>()?[a..b]))
}

/// What every layer's attention of one forward shares.
pub(super) struct At<'a> {
    cache: &'a Cache,
    cos: Tensor,
    sin: Tensor,
    /// Gemma's local layers' rotary tables and sliding-window mask (stacked).
    local: Option<Local>,
    /// The mask stacked once per query head of a key/value head (the f32 path).
    mask: Option<Tensor>,
    /// The integer path's plain vectors.
    plain: Option<Plain>,
    m: usize,
}

/// Gemma 3's local layers' share of [`At`].
struct Local {
    cos: Tensor,
    sin: Tensor,
    mask: Tensor,
}

/// The integer path's share of [`At`], made once per forward.
struct Plain {
    /// The unstacked mask `(m, t)`.
    mask: Vec<f32>,
    /// Which chunks of keys each mask row may look into
    /// ([`kernels::attention::live_chunks`]).
    live: Vec<bool>,
    /// The rotary tables' rows of this forward's positions `(m, hd/2)`.
    cos: Vec<f32>,
    sin: Vec<f32>,
}
