//! What a GGUF's tokenizer can fail at: its own module, so that both tokenizers
//! ([`super::tokenizer`], [`super::spm`]) use it without using each other.

/// Why a GGUF's tokenizer could not be built, or could not read or write a text.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TokenizerError {
    /// A metadata key the tokenizer needs is not there.
    #[error("no `{0}` in the metadata")]
    Missing(String),
    /// A metadata value of the wrong type.
    #[error("`{key}` in the metadata: {why}")]
    Metadata {
        /// The key.
        key: String,
        /// What candle said of it.
        why: String,
    },
    /// A kind of tokenizer this build does not read.
    #[error("{0} is not supported")]
    Unsupported(String),
    /// A vocabulary that does not hold together.
    #[error("{0}")]
    Vocabulary(String),
    /// A byte with no token and no byte fallback.
    #[error("the byte 0x{0:02X} has no token (no byte fallback)")]
    NoByte(u8),
    /// A token id past the vocabulary.
    #[error("token {0} is outside the vocabulary")]
    UnknownToken(u32),
    /// The `tokenizers` library's own error, in its words.
    #[error("{0}")]
    Library(String),
}
