//! The instruction encoder: all-MiniLM-L6-v2 (BERT) in candle, mask-weighted mean
//! pooling, L2-normalised, 384-d, cached per text.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config};
use tokenizers::Tokenizer;

/// Width of an embedding.
pub const DIM: usize = 384;

/// Longest instruction the encoder takes, in bytes; longer text is refused.
pub const MAX_TEXT_BYTES: usize = 1024;

/// Why a text could not be embedded or the model could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// A model file could not be read or made sense of.
    #[error("{path}: {reason}")]
    Load {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// The text is empty (or only spaces).
    #[error("empty instruction")]
    Empty,
    /// The text is longer than [`MAX_TEXT_BYTES`].
    #[error("instruction of {0} bytes is longer than the {MAX_TEXT_BYTES}-byte limit")]
    TooLong(usize),
    /// The model failed while running.
    #[error("encoder: {0}")]
    Run(String),
}

/// So that the training and evaluation code, which speaks candle's `Result`, can use
/// `?` on an embedding.
impl From<EncoderError> for candle_core::Error {
    fn from(e: EncoderError) -> Self {
        candle_core::Error::wrap(e)
    }
}

fn run_err(e: impl std::fmt::Display) -> EncoderError {
    EncoderError::Run(e.to_string())
}

/// The sentence encoder.
pub struct Encoder {
    model: BertModel,
    tokenizer: Tokenizer,
    device: Device,
    cache: Mutex<HashMap<String, Vec<f32>>>,
}

impl Encoder {
    /// Loads `model.safetensors`, `config.json` and `tokenizer.json` from `dir` (any BERT
    /// sentence encoder laid out like all-MiniLM-L6-v2).
    pub fn load(dir: &Path) -> Result<Encoder, EncoderError> {
        let load = |file: &str, reason: String| EncoderError::Load {
            path: dir.join(file).display().to_string(),
            reason,
        };
        let cfg_text = std::fs::read_to_string(dir.join("config.json"))
            .map_err(|e| load("config.json", e.to_string()))?;
        let config: Config =
            serde_json::from_str(&cfg_text).map_err(|e| load("config.json", e.to_string()))?;
        let mut tokenizer = Tokenizer::from_file(dir.join("tokenizer.json"))
            .map_err(|e| load("tokenizer.json", e.to_string()))?;
        // The file pads every input to 128 tokens; one sentence needs no padding.
        tokenizer.with_padding(None);
        let device = Device::Cpu;
        let weights = dir.join("model.safetensors");
        // Safety: the file is memory-mapped read-only; sayzen never writes model files
        // while they are loaded (the cache replaces a model folder by rename).
        let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], DType::F32, &device) }
            .map_err(|e| load("model.safetensors", e.to_string()))?;
        let model =
            BertModel::load(vb, &config).map_err(|e| load("model.safetensors", e.to_string()))?;
        Ok(Encoder {
            model,
            tokenizer,
            device,
            cache: Mutex::new(HashMap::new()),
        })
    }

    /// all-MiniLM-L6-v2 from the model cache, fetched on first use
    /// ([`crate::models::resolve`]).
    pub fn from_cache() -> Result<Encoder, EncoderError> {
        let dir =
            crate::models::resolve(crate::models::MINILM.name).map_err(|e| EncoderError::Load {
                path: crate::models::cache_dir()
                    .join(crate::models::MINILM.name)
                    .display()
                    .to_string(),
                reason: e.to_string(),
            })?;
        Encoder::load(&dir)
    }

    /// The embedding of `text`: 384 floats of unit length. Cached per exact text.
    pub fn embed(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        if text.trim().is_empty() {
            return Err(EncoderError::Empty);
        }
        if text.len() > MAX_TEXT_BYTES {
            return Err(EncoderError::TooLong(text.len()));
        }
        if let Some(v) = self.cache.lock().ok().and_then(|c| c.get(text).cloned()) {
            return Ok(v);
        }
        let v = self.embed_uncached(text)?;
        if let Ok(mut c) = self.cache.lock() {
            c.insert(text.to_string(), v.clone());
        }
        Ok(v)
    }

    /// The embedding without looking in or filling the cache (for timing).
    pub fn embed_uncached(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        let enc = self.tokenizer.encode(text, true).map_err(run_err)?;
        let n = enc.get_ids().len();
        let ids = Tensor::from_slice(enc.get_ids(), (1, n), &self.device).map_err(run_err)?;
        let types =
            Tensor::from_slice(enc.get_type_ids(), (1, n), &self.device).map_err(run_err)?;
        let mask =
            Tensor::from_slice(enc.get_attention_mask(), (1, n), &self.device).map_err(run_err)?;
        let hidden = self
            .model
            .forward(&ids, &types, Some(&mask))
            .map_err(run_err)?; // (1, n, 384)
        let m = mask
            .to_dtype(DType::F32)
            .and_then(|m| m.unsqueeze(2))
            .map_err(run_err)?; // (1, n, 1)
        let summed = hidden
            .broadcast_mul(&m)
            .and_then(|h| h.sum(1))
            .map_err(run_err)?; // (1, 384)
        let count = m.sum(1).map_err(run_err)?; // (1, 1)
        let mean = summed.broadcast_div(&count).map_err(run_err)?;
        let norm = mean
            .sqr()
            .and_then(|s| s.sum_keepdim(1))
            .and_then(|s| s.sqrt())
            .map_err(run_err)?;
        let unit = mean.broadcast_div(&norm).map_err(run_err)?;
        unit.squeeze(0)
            .and_then(|u| u.to_vec1::<f32>())
            .map_err(run_err)
    }

    /// Texts embedded so far.
    pub fn cached(&self) -> usize {
        self.cache.lock().map(|c| c.len()).unwrap_or(0)
    }
}

/// Cosine similarity of two unit vectors (their dot product).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
