//! The tokenizer of a GGUF model, built from its own `tokenizer.ggml.*` metadata:
//! byte-level BPE (`gpt2`: SmolLM2) or SentencePiece-style score merging (`llama`:
//! Gemma 3, [`super::spm`]).

use candle_core::quantized::gguf_file;
use tokenizers::decoders::byte_level::ByteLevel as ByteLevelDecoder;
use tokenizers::models::bpe::BPE;
use tokenizers::pre_tokenizers::byte_level::ByteLevel;
use tokenizers::pre_tokenizers::digits::Digits;
use tokenizers::pre_tokenizers::sequence::Sequence;
use tokenizers::pre_tokenizers::PreTokenizerWrapper;
use tokenizers::{AddedToken, Tokenizer};

use super::spm::Spm;

pub use super::token_error::TokenizerError;

fn meta(key: &str) -> impl Fn(candle_core::Error) -> TokenizerError + '_ {
    move |e| TokenizerError::Metadata {
        key: key.to_string(),
        why: e.to_string(),
    }
}

fn library(e: impl std::fmt::Display) -> TokenizerError {
    TokenizerError::Library(e.to_string())
}

/// A GGUF model's tokenizer.
#[derive(Clone, Debug)]
pub enum TextTokenizer {
    /// Byte-level BPE.
    Bpe(Box<Tokenizer>),
    /// SentencePiece-style score merging.
    Spm(Box<Spm>),
}

impl TextTokenizer {
    /// The tokens of `text` (no BOS).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>, TokenizerError> {
        match self {
            TextTokenizer::Bpe(t) => Ok(t.encode(text, false).map_err(library)?.get_ids().to_vec()),
            TextTokenizer::Spm(t) => t.encode(text),
        }
    }

    /// The text of `tokens`.
    pub fn decode(&self, tokens: &[u32]) -> Result<String, TokenizerError> {
        match self {
            TextTokenizer::Bpe(t) => t.decode(tokens, false).map_err(library),
            TextTokenizer::Spm(t) => t.decode(tokens),
        }
    }

    /// How many tokens the vocabulary has.
    pub fn vocab_size(&self) -> usize {
        match self {
            TextTokenizer::Bpe(t) => t.get_vocab_size(true),
            TextTokenizer::Spm(t) => t.vocab_size(),
        }
    }
}

fn strings(content: &gguf_file::Content, k: &str) -> Result<Vec<String>, TokenizerError> {
    md(content, k)?
        .to_vec()
        .map_err(meta(k))?
        .iter()
        .map(|v| v.to_string().cloned().map_err(meta(k)))
        .collect()
}

fn md<'a>(
    content: &'a gguf_file::Content,
    k: &str,
) -> Result<&'a gguf_file::Value, TokenizerError> {
    content
        .metadata
        .get(k)
        .ok_or_else(|| TokenizerError::Missing(k.to_string()))
}

fn types(content: &gguf_file::Content) -> Result<Vec<i32>, TokenizerError> {
    let k = "tokenizer.ggml.token_type";
    match content.metadata.get(k) {
        Some(v) => v
            .to_vec()
            .map_err(meta(k))?
            .iter()
            .map(|t| t.to_i32().map_err(meta(k)))
            .collect(),
        None => Ok(Vec::new()),
    }
}

/// The tokenizer a GGUF's `tokenizer.ggml.*` metadata describes: `gpt2` (byte-level
/// BPE; the `smollm` pre-tokenizer: digits one by one, then GPT-2's split) or `llama`
/// (score merging with byte fallback, no space prefix: Gemma 3's).
pub fn tokenizer_from_gguf(content: &gguf_file::Content) -> Result<TextTokenizer, TokenizerError> {
    let model = md(content, "tokenizer.ggml.model")?
        .to_string()
        .map_err(meta("tokenizer.ggml.model"))?;
    match model.as_str() {
        "gpt2" => Ok(TextTokenizer::Bpe(Box::new(bpe_from_gguf(content)?))),
        "llama" => {
            let prefix = content
                .metadata
                .get("tokenizer.ggml.add_space_prefix")
                .and_then(|v| v.to_bool().ok())
                .unwrap_or(true);
            if prefix {
                return Err(TokenizerError::Unsupported(
                    "a `llama` tokenizer that adds a space prefix (Gemma 3's adds none)".into(),
                ));
            }
            let k = "tokenizer.ggml.scores";
            let scores = md(content, k)?
                .to_vec()
                .map_err(meta(k))?
                .iter()
                .map(|v| v.to_f32().map_err(meta(k)))
                .collect::<Result<Vec<f32>, _>>()?;
            Ok(TextTokenizer::Spm(Box::new(Spm::new(
                strings(content, "tokenizer.ggml.tokens")?,
                scores,
                types(content)?,
            )?)))
        }
        _ => Err(TokenizerError::Unsupported(format!(
            "tokenizer model `{model}` (byte-level BPE `gpt2` and SentencePiece `llama` are)"
        ))),
    }
}

fn bpe_from_gguf(content: &gguf_file::Content) -> Result<Tokenizer, TokenizerError> {
    let strings = |k: &str| strings(content, k);
    let tokens = strings("tokenizer.ggml.tokens")?;
    let merges: Vec<(String, String)> = strings("tokenizer.ggml.merges")?
        .into_iter()
        .map(|m| match m.split_once(' ') {
            Some((a, b)) => Ok((a.to_string(), b.to_string())),
            None => Err(TokenizerError::Vocabulary(format!(
                "merge `{m}` is not two symbols"
            ))),
        })
        .collect::<Result<_, _>>()?;
    let types = types(content)?;
    let vocab: ahash::AHashMap<String, u32> = tokens
        .iter()
        .enumerate()
        .map(|(i, t)| (t.clone(), i as u32))
        .collect();
    let bpe = BPE::builder()
        .vocab_and_merges(vocab, merges)
        .build()
        .map_err(library)?;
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
        Some(other) => {
            return Err(TokenizerError::Unsupported(format!(
                "pre-tokenizer `{other}`"
            )))
        }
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
    tok.add_special_tokens(special).map_err(library)?;
    Ok(tok)
}
