//! What can go wrong training a skill.

use std::path::PathBuf;

/// A training failure.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The tensors failed (shapes, a missing weight, a corrupt file).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// The instruction encoder failed.
    #[error(transparent)]
    Encoder(#[from] crate::encoder::EncoderError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The weights in `--out` are not a policy of the variant asked for.
    #[error("{path} is not a {variant} policy")]
    NotPolicy {
        /// The weights.
        path: PathBuf,
        /// The variant asked for.
        variant: String,
    },
    /// A worker thread panicked.
    #[error("a training worker panicked")]
    Worker,
}

/// A training result.
pub type Result<T> = std::result::Result<T, TrainError>;

/// An IO error on `path`.
pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}
