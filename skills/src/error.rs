//! What the skills' own code fails at, typed, carried in candle's error where the
//! training and evaluation code speaks candle's `Result` (its text unchanged).

/// An error of the skills' networks, files and training.
#[derive(Debug, thiserror::Error)]
pub enum SkillsError {
    /// A file that cannot be read or parsed.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A tensor the network needs is not in its weights file.
    #[error("no tensor {0:?} in the weights file")]
    MissingTensor(String),
    /// A tensor of another shape than the network's.
    #[error("tensor {name:?} is {file:?} in the weights file, the network wants {want:?}")]
    TensorShape {
        /// The tensor.
        name: String,
        /// Its shape in the file.
        file: Vec<usize>,
        /// The network's.
        want: Vec<usize>,
    },
    /// Training asked of no samples.
    #[error("no training samples")]
    NoSamples,
    /// The refine stage asked of a network without the finer keypoint.
    #[error("the network has no finer keypoint")]
    NoRefine,
    /// A thread of a sharded training step panicked.
    #[error("a shard of a training step panicked")]
    ShardPanicked,
    /// A weights file of another head than the one asked for.
    #[error("{path} is not a {want} ({why})")]
    WrongHead {
        /// The file.
        path: String,
        /// What was asked for ("policy", "value network").
        want: &'static str,
        /// What it is.
        why: &'static str,
    },
    /// A convolution of a kernel that is not square, or a stride of 0.
    #[error("conv: kernel {k}×{k2}, stride {stride}")]
    ConvShape {
        /// Kernel height.
        k: usize,
        /// Kernel width.
        k2: usize,
        /// Stride.
        stride: usize,
    },
    /// Our unfold asked of a tensor that is not contiguous.
    #[error("unfold: a non-contiguous tensor")]
    NotContiguous,
}

impl SkillsError {
    /// [`SkillsError::File`] of `path`.
    pub fn file(
        path: &std::path::Path,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> SkillsError {
        SkillsError::File {
            path: path.display().to_string(),
            source: source.into(),
        }
    }
}

impl From<SkillsError> for candle_core::Error {
    fn from(e: SkillsError) -> Self {
        candle_core::Error::wrap(e)
    }
}
