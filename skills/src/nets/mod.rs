//! The networks, one per file: the policy trunk and head ([`policy`]), its FiLM
//! ([`film`]), word maps ([`word_maps`]), a finer keypoint on a crop ([`refine`]), cross-attention ([`xattn`]) and
//! token-concatenation ([`tokens`]) conditioning, shared layers ([`layers`]),
//! what a network is ([`config`], serialised next to its weights) and how it learns
//! ([`loss`]).

pub mod config;
pub mod film;
pub mod layers;
pub mod loss;
pub mod policy;
pub mod refine;
pub mod tokens;
pub mod word_maps;
pub mod xattn;

pub use config::{Head, PolicyConfig, Variant, SKILL_IDS, SOFTMAX_START};
pub use loss::{
    loss, loss_with_keypoints, smooth_label, target_maps, value_loss, Loss, Targets,
    KEYPOINT_WEIGHT, LABEL_SIGMA, MAP_SIGMA,
};
pub use policy::{Decision, ObjectEstimate, Policy};
