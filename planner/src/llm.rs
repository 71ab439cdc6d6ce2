//! The planner's language model: a llama-architecture GGUF (SmolLM2-135M-Instruct Q4_1
//! by default) in candle, its tokenizer built from the GGUF's own metadata, and the one
//! call the planner needs: the log-likelihood of each of many candidate continuations
//! after one shared prompt.
//!
//! Scoring never re-runs a shared prefix. [`Llm::prime`] runs a fixed preamble (the
//! few-shot examples) once and keeps its KV cache; [`Llm::score`] runs the step's own
//! prefix once on a copy of it, then walks a trie of the candidates' tokens depth first,
//! one forward per trie node that has children, copying the cache only at branches
//! (candle's tensors are immutable and shared, so a copy is cheap). Candidates that
//! share "pick up the" pay for it once.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::quantized::gguf_file;
use candle_core::{Device, Tensor};
use candle_transformers::models::quantized_llama::ModelWeights;
use tokenizers::decoders::byte_level::ByteLevel as ByteLevelDecoder;
use tokenizers::models::bpe::BPE;
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::pre_tokenizers::digits::Digits;
use tokenizers::pre_tokenizers::sequence::Sequence;
use tokenizers::pre_tokenizers::PreTokenizerWrapper;
use tokenizers::{AddedToken, Tokenizer};

/// Why a model cannot be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a GGUF model we can run.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The tokenizer refused a text.
    #[error("tokenizer: {0}")]
    Tokenize(String),
    /// The model's forward pass failed.
    #[error("model: {0}")]
    Model(#[from] candle_core::Error),
    /// A prompt and its continuation do not fit the context.
    #[error("{tokens} tokens do not fit the model's context of {context}")]
    TooLong {
        /// Tokens asked for.
        tokens: usize,
        /// The context length.
        context: usize,
    },
}

/// A text's tokens.
pub type Tokens = Vec<u32>;

/// A byte-level BPE tokenizer from a GGUF's `tokenizer.ggml.*` metadata (`gpt2` model;
/// the `smollm` pre-tokenizer: digits one by one, then GPT-2's split).
pub fn tokenizer_from_gguf(content: &gguf_file::Content) -> Result<Tokenizer, String> {
    let md = |k: &str| {
        content
            .metadata
            .get(k)
            .ok_or_else(|| format!("no `{k}` in the metadata"))
    };
    let model = md("tokenizer.ggml.model")?
        .to_string()
        .map_err(|e| e.to_string())?;
    if model != "gpt2" {
        return Err(format!(
            "tokenizer model `{model}` is not supported (byte-level BPE, `gpt2`, is)"
        ));
    }
    let strings = |k: &str| -> Result<Vec<String>, String> {
        md(k)?
            .to_vec()
            .map_err(|e| e.to_string())?
            .iter()
            .map(|v| v.to_string().cloned().map_err(|e| e.to_string()))
            .collect()
    };
    let tokens = strings("tokenizer.ggml.tokens")?;
    let merges: Vec<(String, String)> = strings("tokenizer.ggml.merges")?
        .into_iter()
        .map(|m| match m.split_once(' ') {
            Some((a, b)) => Ok((a.to_string(), b.to_string())),
            None => Err(format!("merge `{m}` is not two symbols")),
        })
        .collect::<Result<_, _>>()?;
    let types: Vec<i32> = match content.metadata.get("tokenizer.ggml.token_type") {
        Some(v) => v
            .to_vec()
            .map_err(|e| e.to_string())?
            .iter()
            .map(|t| t.to_i32().map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    let vocab: ahash::AHashMap<String, u32> = tokens
        .iter()
        .enumerate()
        .map(|(i, t)| (t.clone(), i as u32))
        .collect();
    let bpe = BPE::builder()
        .vocab_and_merges(vocab, merges)
        .build()
        .map_err(|e| e.to_string())?;
    let mut tok = Tokenizer::new(bpe);
    let pre = match content
        .metadata
        .get("tokenizer.ggml.pre")
        .and_then(|v| v.to_string().ok())
        .map(|s| s.as_str())
    {
        Some("smollm") => Sequence::new(vec![
            PreTokenizerWrapper::Digits(Digits::new(true)),
            PreTokenizerWrapper::ByteLevel(ByteLevel::new(false, true, true)),
        ]),
        Some("gpt2") | Some("default") | None => {
            Sequence::new(vec![PreTokenizerWrapper::ByteLevel(ByteLevel::new(
                false, true, true,
            ))])
        }
        Some(other) => return Err(format!("pre-tokenizer `{other}` is not supported")),
    };
    tok.with_pre_tokenizer(Some(pre));
    tok.with_decoder(Some(ByteLevelDecoder::default()));
    // Control tokens (type 3: `<|im_start|>` and the like) are matched whole.
    let special: Vec<AddedToken> = tokens
        .iter()
        .zip(types.iter())
        .filter(|(_, &t)| t == 3)
        .map(|(s, _)| AddedToken::from(s.clone(), true))
        .collect();
    tok.add_special_tokens(special).map_err(|e| e.to_string())?;
    Ok(tok)
}

/// A primed model: the KV cache after some tokens, and the distribution of the next.
#[derive(Clone)]
pub struct Primed {
    model: ModelWeights,
    /// Tokens in the cache.
    len: usize,
    /// Log-probabilities of the next token, (vocab,).
    next: Vec<f32>,
}

impl Primed {
    /// Tokens in its cache.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing has been run.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Log-probability of `token` as the next one (−∞ outside the vocabulary).
    pub fn next_logprob(&self, token: u32) -> f32 {
        self.next
            .get(token as usize)
            .copied()
            .unwrap_or(f32::NEG_INFINITY)
    }
}

/// A loaded language model with its tokenizer.
pub struct Llm {
    model: ModelWeights,
    tokenizer: Tokenizer,
    context: usize,
    device: Device,
    /// Forward passes run so far (each over one or more tokens).
    pub forwards: u64,
    /// The file's name, for reports.
    pub name: String,
}

fn log_softmax(logits: &Tensor) -> candle_core::Result<Vec<f32>> {
    let v = logits.squeeze(0)?.to_dtype(candle_core::DType::F32)?;
    candle_nn::ops::log_softmax(&v, 0)?.to_vec1::<f32>()
}

impl Llm {
    /// Loads a llama-architecture GGUF; its tokenizer comes from its own metadata.
    pub fn load(path: &Path) -> Result<Llm, LlmError> {
        let p = path.display().to_string();
        let mut file = std::fs::File::open(path).map_err(|source| LlmError::Io {
            path: p.clone(),
            source,
        })?;
        let format = |reason: String| LlmError::Format {
            path: p.clone(),
            reason,
        };
        let content = gguf_file::Content::read(&mut file)
            .map_err(|e| format(format!("not a readable GGUF file ({e})")))?;
        let arch = content
            .metadata
            .get("general.architecture")
            .and_then(|v| v.to_string().ok())
            .cloned()
            .unwrap_or_default();
        if arch != "llama" {
            return Err(format(format!(
                "architecture `{arch}` is not supported (llama is)"
            )));
        }
        let context = content
            .metadata
            .get("llama.context_length")
            .and_then(|v| v.to_u32().ok())
            .unwrap_or(2048) as usize;
        let tokenizer = tokenizer_from_gguf(&content).map_err(&format)?;
        let device = Device::Cpu;
        let model = ModelWeights::from_gguf(content, &mut file, &device)
            .map_err(|e| format(format!("weights: {e}")))?;
        Ok(Llm {
            model,
            tokenizer,
            // candle's llama precomputes rotary tables for 4096 positions.
            context: context.min(4096),
            device,
            forwards: 0,
            name: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        })
    }

    /// The tokens of `text` (no BOS: the model adds none).
    pub fn tokenize(&self, text: &str) -> Result<Tokens, LlmError> {
        let enc = self
            .tokenizer
            .encode(text, false)
            .map_err(|e| LlmError::Tokenize(e.to_string()))?;
        Ok(enc.get_ids().to_vec())
    }

    /// The text of `tokens`.
    pub fn detokenize(&self, tokens: &[u32]) -> Result<String, LlmError> {
        self.tokenizer
            .decode(tokens, false)
            .map_err(|e| LlmError::Tokenize(e.to_string()))
    }

    fn run(
        &mut self,
        model: &mut ModelWeights,
        tokens: &[u32],
        at: usize,
    ) -> Result<Vec<f32>, LlmError> {
        if at + tokens.len() > self.context {
            return Err(LlmError::TooLong {
                tokens: at + tokens.len(),
                context: self.context,
            });
        }
        let x = Tensor::new(tokens, &self.device)?.unsqueeze(0)?;
        let logits = model.forward(&x, at)?;
        self.forwards += 1;
        Ok(log_softmax(&logits)?)
    }

    /// Runs `tokens` from an empty cache (a fixed preamble, kept for the process's life).
    pub fn prime(&mut self, tokens: &[u32]) -> Result<Primed, LlmError> {
        if tokens.is_empty() {
            return Err(LlmError::Tokenize("an empty preamble".into()));
        }
        let mut model = self.model.clone();
        model.clear_kv_cache();
        let next = self.run(&mut model, tokens, 0)?;
        Ok(Primed {
            model,
            len: tokens.len(),
            next,
        })
    }

    /// `base` followed by `tokens` (the step's own prefix), on a copy of `base`'s cache.
    pub fn extend(&mut self, base: &Primed, tokens: &[u32]) -> Result<Primed, LlmError> {
        if tokens.is_empty() {
            return Ok(base.clone());
        }
        // The model (its cache) is copied; the old next-token distribution is not.
        let mut model = base.model.clone();
        let next = self.run(&mut model, tokens, base.len)?;
        Ok(Primed {
            model,
            len: base.len + tokens.len(),
            next,
        })
    }

    /// The summed log-probability of each candidate's tokens after `prefix`.
    pub fn score(&mut self, prefix: &Primed, candidates: &[Tokens]) -> Result<Vec<f64>, LlmError> {
        // A trie of the candidates' tokens: node → children by token, and where each
        // candidate ends.
        let mut children: Vec<BTreeMap<u32, usize>> = vec![BTreeMap::new()];
        let mut ends: Vec<usize> = Vec::with_capacity(candidates.len());
        for c in candidates {
            if c.is_empty() {
                return Err(LlmError::Tokenize("an empty candidate".into()));
            }
            let mut node = 0;
            for &t in c {
                let next = children.len();
                node = *children[node].entry(t).or_insert(next);
                if node == next {
                    children.push(BTreeMap::new());
                }
            }
            ends.push(node);
        }
        // Depth first: (node, state whose `next` is the distribution after the node).
        let mut logprob = vec![0f64; children.len()];
        let mut stack: Vec<(usize, Primed)> = vec![(0, prefix.clone())];
        while let Some((node, state)) = stack.pop() {
            for (&tok, &child) in &children[node] {
                let lp = state.next.get(tok as usize).copied().ok_or_else(|| {
                    LlmError::Tokenize(format!("token {tok} is outside the vocabulary"))
                })?;
                logprob[child] = logprob[node] + lp as f64;
                if !children[child].is_empty() {
                    stack.push((child, self.extend(&state, &[tok])?));
                }
            }
        }
        Ok(ends.into_iter().map(|n| logprob[n]).collect())
    }

    /// Scores `candidates` (texts) after `prefix` text on `base`: (log-probability, tokens)
    /// per candidate.
    pub fn score_texts(
        &mut self,
        base: &Primed,
        prefix: &str,
        candidates: &[String],
    ) -> Result<Vec<(f64, usize)>, LlmError> {
        let p = self.tokenize(prefix)?;
        let state = self.extend(base, &p)?;
        let toks: Vec<Tokens> = candidates
            .iter()
            .map(|c| self.tokenize(c))
            .collect::<Result<_, _>>()?;
        let lp = self.score(&state, &toks)?;
        Ok(lp.into_iter().zip(toks.iter().map(|t| t.len())).collect())
    }
}

/// The language model with the few-shot preamble run once and kept: what a planner
/// holds for its life.
pub struct StepScorer {
    llm: Llm,
    base: Primed,
}

impl StepScorer {
    /// Primes `llm` with `preamble`.
    pub fn new(mut llm: Llm, preamble: &str) -> Result<StepScorer, LlmError> {
        let tokens = llm.tokenize(preamble)?;
        let base = llm.prime(&tokens)?;
        Ok(StepScorer { llm, base })
    }

    /// The model.
    pub fn llm(&self) -> &Llm {
        &self.llm
    }

    /// (log-probability, tokens) of each candidate text as the next step of
    /// `instruction` after `history`.
    pub fn step(
        &mut self,
        instruction: &str,
        history: &[String],
        candidates: &[String],
    ) -> Result<Vec<(f64, usize)>, LlmError> {
        let prefix = crate::prompt::step_prompt(instruction, history);
        let conts: Vec<String> = candidates
            .iter()
            .map(|c| crate::prompt::continuation(c))
            .collect();
        self.llm.score_texts(&self.base, &prefix, &conts)
    }
}
