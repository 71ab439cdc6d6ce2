//! A trained low-rank adapter as a file: safetensors with two matrices per updated
//! product (`blk.N.TARGET.lora_a` `(in, r)`, `blk.N.TARGET.lora_b` `(r, out)`) and its
//! settings in the header's metadata (rank, scale, the prompt format it was trained
//! with, the base model's sha256, seed and steps). Merged into the weights once, at load:
//! `W += scale · A · B`, so a tuned step costs what a base step costs.
//!
//! The matrices update the products as [`crate::model::Weights`] stores them: `(in,
//! out)`, query, key and value side by side with the query pre-scaled by 1/√head_dim,
//! gate and up side by side.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};

use crate::model::Weights;

/// The products a layer's adapter updates, in the order they are stored.
pub const TARGETS: [&str; 4] = ["qkv", "o", "gate_up", "down"];

/// Why an adapter cannot be read, written or applied.
#[derive(Debug, thiserror::Error)]
pub enum AdapterError {
    /// The file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not an adapter this planner can use.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The adapter does not fit the model.
    #[error("the adapter does not fit the model: {0}")]
    Mismatch(String),
}

/// A low-rank adapter and what it was trained with.
#[derive(Clone, Debug)]
pub struct Adapter {
    /// Rank of each update.
    pub rank: usize,
    /// The factor each `A · B` is multiplied by (alpha / rank).
    pub scale: f64,
    /// The first layer updated; the layers from it on have an update each.
    pub first_layer: usize,
    /// The base model file's sha256 (hex).
    pub base_sha256: String,
    /// The prompt format it was trained with ([`crate::prompt::Format::name`]).
    pub format: String,
    /// Other settings, for reports (seed, steps, examples, …).
    pub info: HashMap<String, String>,
    /// Per layer, per [`TARGETS`]: `(A, B)`.
    pub layers: Vec<Vec<(Tensor, Tensor)>>,
}

impl Adapter {
    /// Writes the adapter (f32 matrices, settings in the metadata).
    pub fn save(&self, path: &Path) -> Result<(), AdapterError> {
        let mut tensors: Vec<(String, Tensor)> = Vec::new();
        for (i, layer) in self.layers.iter().enumerate() {
            let i = i + self.first_layer;
            for (t, (a, b)) in TARGETS.iter().zip(layer) {
                tensors.push((format!("blk.{i}.{t}.lora_a"), a.clone()));
                tensors.push((format!("blk.{i}.{t}.lora_b"), b.clone()));
            }
        }
        let mut meta = self.info.clone();
        meta.insert("rank".into(), self.rank.to_string());
        meta.insert("scale".into(), self.scale.to_string());
        meta.insert("first_layer".into(), self.first_layer.to_string());
        meta.insert("base_sha256".into(), self.base_sha256.clone());
        meta.insert("format".into(), self.format.clone());
        meta.insert("sayzen".into(), "planner-lora-1".into());
        safetensors::serialize_to_file(tensors, Some(meta), path).map_err(|e| AdapterError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(e.to_string()),
        })
    }

    /// Reads an adapter written by [`Adapter::save`].
    pub fn load(path: &Path) -> Result<Adapter, AdapterError> {
        let p = path.display().to_string();
        let bad = |reason: String| AdapterError::Format {
            path: p.clone(),
            reason,
        };
        let buf = std::fs::read(path).map_err(|source| AdapterError::Io {
            path: p.clone(),
            source,
        })?;
        let (_, header) = safetensors::SafeTensors::read_metadata(&buf)
            .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
        let mut meta = header.metadata().clone().unwrap_or_default();
        if meta.get("sayzen").map(String::as_str) != Some("planner-lora-1") {
            return Err(bad(
                "not a sayzen planner adapter (no `sayzen: planner-lora-1`)".into(),
            ));
        }
        let num = |meta: &HashMap<String, String>, k: &str| -> Result<f64, AdapterError> {
            meta.get(k)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("metadata `{k}` missing or not a number")))
        };
        let rank = num(&meta, "rank")? as usize;
        let scale = num(&meta, "scale")?;
        let first_layer = num(&meta, "first_layer")? as usize;
        let mut tensors = candle_core::safetensors::load_buffer(&buf, &Device::Cpu)
            .map_err(|e| bad(format!("tensors: {e}")))?;
        let mut layers = Vec::new();
        for i in first_layer.. {
            if !tensors.contains_key(&format!("blk.{i}.{}.lora_a", TARGETS[0])) {
                break;
            }
            let mut layer = Vec::new();
            for t in TARGETS {
                let mut take = |k: String| {
                    tensors
                        .remove(&k)
                        .ok_or_else(|| bad(format!("no tensor `{k}`")))
                        .and_then(|x| x.to_dtype(DType::F32).map_err(|e| bad(e.to_string())))
                };
                let a = take(format!("blk.{i}.{t}.lora_a"))?;
                let b = take(format!("blk.{i}.{t}.lora_b"))?;
                match (a.dims(), b.dims()) {
                    ([_, ra], [rb, _]) if *ra == rank && *rb == rank => {}
                    _ => {
                        return Err(bad(format!(
                            "layer {i} {t}: shapes {:?} and {:?} are not rank {rank}",
                            a.dims(),
                            b.dims()
                        )))
                    }
                }
                layer.push((a, b));
            }
            layers.push(layer);
        }
        if layers.is_empty() || !tensors.is_empty() {
            return Err(bad(format!(
                "{} layers read, {} tensors left over",
                layers.len(),
                tensors.len()
            )));
        }
        let take = |meta: &mut HashMap<String, String>, k: &str| meta.remove(k).unwrap_or_default();
        let base_sha256 = take(&mut meta, "base_sha256");
        let format = take(&mut meta, "format");
        for k in ["rank", "scale", "first_layer", "sayzen"] {
            meta.remove(k);
        }
        Ok(Adapter {
            rank,
            scale,
            first_layer,
            base_sha256,
            format,
            info: meta,
            layers,
        })
    }

    /// Size of the update in parameters.
    pub fn parameters(&self) -> usize {
        self.layers
            .iter()
            .flatten()
            .map(|(a, b)| a.elem_count() + b.elem_count())
            .sum()
    }

    /// A fingerprint of the matrices' values in order (FNV-1a over their f32 bits, hex):
    /// equal for equal adapters whatever the file's metadata order.
    pub fn fingerprint(&self) -> Result<String, AdapterError> {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for (a, b) in self.layers.iter().flatten() {
            for m in [a, b] {
                let v = m
                    .flatten_all()
                    .and_then(|m| m.to_vec1::<f32>())
                    .map_err(|e| AdapterError::Mismatch(e.to_string()))?;
                for x in v {
                    for byte in x.to_bits().to_le_bytes() {
                        h = (h ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
                    }
                }
            }
        }
        Ok(format!("{h:016x}"))
    }

    /// Adds every `scale · A · B` to the weights it updates.
    pub(crate) fn merge_into(&self, w: &mut Weights) -> Result<(), AdapterError> {
        if self.first_layer + self.layers.len() != w.layers.len() {
            return Err(AdapterError::Mismatch(format!(
                "layers {} to {} for a model of {}",
                self.first_layer,
                self.first_layer + self.layers.len(),
                w.layers.len()
            )));
        }
        let err = |e: candle_core::Error| AdapterError::Mismatch(e.to_string());
        let (_, top) = w.layers.split_at_mut(self.first_layer);
        for (i, (l, ad)) in top.iter_mut().zip(&self.layers).enumerate() {
            let i = i + self.first_layer;
            let mats = [&mut l.wqkv, &mut l.wo, &mut l.gate_up, &mut l.down];
            for (((m, (a, b)), t), lora) in mats.into_iter().zip(ad).zip(TARGETS).zip(&mut l.lora) {
                let sb = (b * self.scale).map_err(err)?;
                let delta = a.matmul(&sb).map_err(err)?;
                if delta.dims() != m.dims() {
                    return Err(AdapterError::Mismatch(format!(
                        "layer {i} {t}: update {:?} for weights {:?}",
                        delta.dims(),
                        m.dims()
                    )));
                }
                *m = (&*m + delta).map_err(err)?;
                // The integer kernels add the update as a product of its own.
                *lora = Some(match lora.take() {
                    Some((a0, b0)) => (
                        Tensor::cat(&[&a0, a], 1).map_err(err)?,
                        Tensor::cat(&[&b0, &sb], 0).map_err(err)?,
                    ),
                    None => (a.clone(), sb),
                });
            }
        }
        Ok(())
    }
}
