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

use std::path::Path;

use candle_core::quantized::gguf_file;

use crate::kernels::Kernel;
use crate::model::{Cache, Weights};

mod scorer;
mod spm;
mod token_error;
mod tokenizer;
mod trie;

pub use scorer::StepScorer;
pub use spm::Spm;
pub use tokenizer::{tokenizer_from_gguf, TextTokenizer, TokenizerError};
use trie::Trie;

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
    Tokenize(#[from] TokenizerError),
    /// Nothing to run: an empty preamble, candidate or history.
    #[error("tokenizer: {0}")]
    Empty(&'static str),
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

/// One candidate continuation as the model scores it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CandidateLp {
    /// Summed log-probability of its tokens.
    pub logprob: f64,
    /// How many tokens it has.
    pub tokens: usize,
    /// The largest gap, over its tokens, between the log-probability of the model's own
    /// most likely token and of the candidate's (0 when the model would have written
    /// every token of it itself).
    pub worst_gap: f64,
    /// Log-probability of the candidate under decoding constrained to the candidates:
    /// at each of its tokens, the model's probability renormalised over the tokens that
    /// some candidate continues with there (the candidates' trie). Over all candidates
    /// these sum to 1.
    pub constrained: f64,
}

/// A primed model: the KV cache after some tokens, and the distribution of the next.
#[derive(Clone)]
pub struct Primed {
    cache: Cache,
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
    weights: Weights,
    tokenizer: TextTokenizer,
    /// The token a sequence starts with, where the model wants one (Gemma 3's `<bos>`).
    bos: Option<u32>,
    context: usize,
    /// Why the integer kernels do not run, where the CPU has them but the file's weights
    /// are of a type they do not read.
    kernel_note: Option<String>,
    /// Forward passes run so far (each over one or more tokens).
    pub forwards: u64,
    /// The file's name, for reports.
    pub name: String,
}

/// Most trie nodes run in one batch; larger candidate sets are scored in groups.
pub const MAX_BATCH_NODES: usize = 768;

impl Llm {
    /// Loads a llama- or Gemma 3-architecture GGUF; its tokenizer comes from its own
    /// metadata.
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
        if arch != "llama" && arch != "gemma3" {
            return Err(format(format!(
                "architecture `{arch}` is not supported (llama and gemma3 are)"
            )));
        }
        let context = content
            .metadata
            .get(&format!("{arch}.context_length"))
            .and_then(|v| v.to_u32().ok())
            .unwrap_or(2048) as usize;
        let tokenizer = tokenizer_from_gguf(&content).map_err(|e| format(e.to_string()))?;
        let add_bos = content
            .metadata
            .get("tokenizer.ggml.add_bos_token")
            .and_then(|v| v.to_bool().ok())
            .unwrap_or(false);
        let bos = match add_bos {
            true => Some(
                content
                    .metadata
                    .get("tokenizer.ggml.bos_token_id")
                    .and_then(|v| v.to_u32().ok())
                    .ok_or_else(|| format("adds a BOS token but names none".into()))?,
            ),
            false => None,
        };
        let context = context.clamp(1, 8192);
        let mut weights = Weights::from_gguf(&content, &mut file, context)
            .map_err(|e| format(format!("weights: {e}")))?;
        let (_, kernel_note) = weights.set_kernel(Kernel::from_env());
        if weights.vocab != tokenizer.vocab_size()
            || bos.is_some_and(|b| b as usize >= weights.vocab)
        {
            return Err(format(format!(
                "{} embeddings for {} tokens",
                weights.vocab,
                tokenizer.vocab_size()
            )));
        }
        Ok(Llm {
            weights,
            tokenizer,
            bos,
            context,
            kernel_note,
            forwards: 0,
            name: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        })
    }

    /// The weights, for training.
    pub(crate) fn weights(&self) -> &Weights {
        &self.weights
    }

    /// Merges a trained adapter into the weights (for good: load the file again for the
    /// base model).
    pub fn apply_adapter(&mut self, adapter: &crate::adapter::Adapter) -> Result<(), LlmError> {
        adapter
            .merge_into(&mut self.weights)
            .map_err(|e| self.format_error(e))
    }

    /// Runs the forward's products with `kernel` (the default: [`Kernel::from_env`]);
    /// returns the kernel that runs ([`Kernel::F32`] where the file's weights are of a
    /// type the integer kernels do not read: [`Llm::kernel_note`] says which).
    pub fn set_kernel(&mut self, kernel: Kernel) -> Kernel {
        let (runs, note) = self.weights.set_kernel(kernel);
        self.kernel_note = note;
        runs
    }

    /// Why the integer kernels asked for do not run, if they do not.
    pub fn kernel_note(&self) -> Option<&str> {
        self.kernel_note.as_deref()
    }

    fn format_error(&self, e: impl std::fmt::Display) -> LlmError {
        LlmError::Format {
            path: self.name.clone(),
            reason: e.to_string(),
        }
    }

    /// The kernel the forward runs.
    pub fn kernel(&self) -> Kernel {
        self.weights.kernel()
    }

    /// The tokens of `text`, with no BOS (a continuation).
    pub fn tokenize(&self, text: &str) -> Result<Tokens, LlmError> {
        Ok(self.tokenizer.encode(text)?)
    }

    /// The tokens of `text` at the start of a sequence: after the model's BOS where it
    /// wants one (Gemma 3; SmolLM2 adds none).
    pub fn tokenize_start(&self, text: &str) -> Result<Tokens, LlmError> {
        let mut tokens: Tokens = self.bos.into_iter().collect();
        tokens.extend(self.tokenize(text)?);
        Ok(tokens)
    }

    /// The text of `tokens`.
    pub fn detokenize(&self, tokens: &[u32]) -> Result<String, LlmError> {
        Ok(self.tokenizer.decode(tokens)?)
    }

    fn run(&mut self, cache: &Cache, tokens: &[u32]) -> Result<(Cache, Vec<f32>), LlmError> {
        let at = cache.len;
        if at + tokens.len() > self.context {
            return Err(LlmError::TooLong {
                tokens: at + tokens.len(),
                context: self.context,
            });
        }
        let out = self.weights.extend(cache, tokens)?;
        self.forwards += 1;
        Ok(out)
    }

    /// Runs `tokens` from an empty cache (a fixed preamble, kept for the process's life).
    pub fn prime(&mut self, tokens: &[u32]) -> Result<Primed, LlmError> {
        if tokens.is_empty() {
            return Err(LlmError::Empty("an empty preamble"));
        }
        let (cache, next) = self.run(&self.weights.empty(), tokens)?;
        Ok(Primed {
            len: cache.len,
            cache,
            next,
        })
    }

    /// `base` followed by `tokens` (the step's own prefix), on a copy of `base`'s cache.
    pub fn extend(&mut self, base: &Primed, tokens: &[u32]) -> Result<Primed, LlmError> {
        if tokens.is_empty() {
            return Ok(base.clone());
        }
        let (cache, next) = self.run(&base.cache, tokens)?;
        Ok(Primed {
            len: cache.len,
            cache,
            next,
        })
    }

    /// The summed log-probability of each candidate's tokens after `prefix`.
    pub fn score(&mut self, prefix: &Primed, candidates: &[Tokens]) -> Result<Vec<f64>, LlmError> {
        Ok(self
            .score_detailed(prefix, candidates)?
            .into_iter()
            .map(|c| c.logprob)
            .collect())
    }

    /// Each candidate's log-likelihood after `prefix`, with how far its least likely
    /// token falls below the model's own choice there: the candidates' trie run as one
    /// batch (tree attention; [`Weights::tree`]), in groups of at most
    /// [`MAX_BATCH_NODES`] nodes.
    pub fn score_detailed(
        &mut self,
        prefix: &Primed,
        candidates: &[Tokens],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let mut out = Vec::with_capacity(candidates.len());
        let mut start = 0;
        while start < candidates.len() {
            // The largest group from `start` whose tokens fit a batch (at least one).
            let mut end = start;
            let mut tokens = 0;
            while end < candidates.len()
                && (end == start || tokens + candidates[end].len() <= MAX_BATCH_NODES)
            {
                tokens += candidates[end].len();
                end += 1;
            }
            out.extend(self.score_group(prefix, &candidates[start..end])?);
            start = end;
        }
        Ok(out)
    }

    fn score_group(
        &mut self,
        prefix: &Primed,
        candidates: &[Tokens],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        self.score_tree(&prefix.cache, &[], Some(&prefix.next), candidates)
    }

    /// Scores `candidates` after `cache` and then `head` (tokens not yet run), in one
    /// forward: `head` as a chain, the candidates' trie hanging from its last token.
    /// `next`: the distribution after the cache, given when `head` is empty.
    fn score_tree(
        &mut self,
        cache: &Cache,
        head: &[u32],
        next: Option<&[f32]>,
        candidates: &[Tokens],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let trie = Trie::new(candidates)?;
        let longest = candidates.iter().map(|c| c.len()).max().unwrap_or(0);
        if cache.len + head.len() + longest > self.context {
            return Err(LlmError::TooLong {
                tokens: cache.len + head.len() + longest,
                context: self.context,
            });
        }
        // The head's tokens, then the trie's nodes that have children (a leaf's
        // distribution is not needed); node ids are in creation order, so parents come
        // first.
        let inner: Vec<usize> = (1..trie.children.len())
            .filter(|&n| !trie.children[n].is_empty())
            .collect();
        let h = head.len();
        let mut row = vec![usize::MAX; trie.children.len()];
        for (r, &n) in inner.iter().enumerate() {
            row[n] = h + r;
        }
        let root = h.checked_sub(1);
        let mut tokens: Vec<u32> = head.to_vec();
        tokens.extend(inner.iter().map(|&n| trie.token[n]));
        let mut parent: Vec<Option<usize>> = (0..h).map(|i| i.checked_sub(1)).collect();
        parent.extend(inner.iter().map(|&n| match trie.parent[n] {
            0 => root,
            p => Some(row[p]),
        }));
        // Rows whose distributions are read: the trie's root (the head's last token, if
        // any) and every inner node.
        let wanted: Vec<usize> = root.into_iter().chain(h..tokens.len()).collect();
        let dists = match (tokens.is_empty(), next) {
            (true, Some(_)) => Vec::new(),
            (true, None) => return Err(LlmError::Empty("nothing to score after")),
            (false, _) => {
                self.forwards += 1;
                self.weights.tree(cache, &tokens, &parent, &wanted)?
            }
        };
        let first = root.map_or(0, |_| 1);
        let root_dist: &[f32] = match root {
            Some(_) => &dists[0],
            None => next.unwrap_or(&[]),
        };
        let dist = |n: usize| -> &[f32] {
            if n == 0 {
                root_dist
            } else {
                &dists[first + row[n] - h]
            }
        };
        Ok(trie.walk(candidates, dist))
    }

    /// The same scores as [`Llm::score_detailed`], one forward per trie node, depth
    /// first, copying the cache at branches: the method this replaced, kept to measure
    /// against.
    pub fn score_sequential(
        &mut self,
        prefix: &Primed,
        candidates: &[Tokens],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let trie = Trie::new(candidates)?;
        let mut dists: Vec<Vec<f32>> = vec![Vec::new(); trie.children.len()];
        dists[0] = prefix.next.clone();
        let mut stack: Vec<(usize, Primed)> = vec![(0, prefix.clone())];
        while let Some((node, state)) = stack.pop() {
            for (&tok, &child) in &trie.children[node] {
                if !trie.children[child].is_empty() {
                    let next = self.extend(&state, &[tok])?;
                    dists[child] = next.next.clone();
                    stack.push((child, next));
                }
            }
        }
        Ok(trie.walk(candidates, |n| &dists[n]))
    }

    /// The log-probability of each token of `tokens` after the ones before it, from an
    /// empty cache in one causal forward (the first token's is 0): to compare the
    /// forward with another implementation's.
    pub fn token_logprobs(&mut self, tokens: &[u32]) -> Result<Vec<f32>, LlmError> {
        if tokens.len() > self.context {
            return Err(LlmError::TooLong {
                tokens: tokens.len(),
                context: self.context,
            });
        }
        let parent: Vec<Option<usize>> = (0..tokens.len()).map(|i| i.checked_sub(1)).collect();
        let wanted: Vec<usize> = (0..tokens.len().saturating_sub(1)).collect();
        let dists = self
            .weights
            .tree(&self.weights.empty(), tokens, &parent, &wanted)?;
        self.forwards += 1;
        let mut out = vec![0.0];
        out.extend(dists.iter().zip(&tokens[1..]).map(|(d, &t)| d[t as usize]));
        Ok(out)
    }

    /// Scores `candidates` (texts) after `prefix` text on `base`.
    pub fn score_texts(
        &mut self,
        base: &Primed,
        prefix: &str,
        candidates: &[String],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let p = self.tokenize(prefix)?;
        let toks: Vec<Tokens> = candidates
            .iter()
            .map(|c| self.tokenize(c))
            .collect::<Result<_, _>>()?;
        self.score_after(base, &p, &toks)
    }

    /// The scores of [`Llm::score_detailed`] after `base` and then `head`: when the step's
    /// prefix and the candidates' tokens fit one batch, one forward runs both (the prefix
    /// as a chain, the trie after it: fewer, larger products than a forward for each).
    pub fn score_after(
        &mut self,
        base: &Primed,
        head: &[u32],
        candidates: &[Tokens],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let total = head.len() + candidates.iter().map(|c| c.len()).sum::<usize>();
        if head.is_empty() || total > MAX_BATCH_NODES {
            let state = self.extend(base, head)?;
            return self.score_detailed(&state, candidates);
        }
        self.score_tree(&base.cache, head, None, candidates)
    }
}
