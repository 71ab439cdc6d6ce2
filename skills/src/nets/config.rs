//! What a policy network is: its conditioning variant, its head, its shape. Serialised
//! next to the weights (`<skill>-<variant>.json`).

use serde::{Deserialize, Serialize};

use crate::features::BINS;

/// Weight of the auxiliary keypoint loss (the training's and the refine stage's).
pub const KEYPOINT_WEIGHT: f64 = 10.0;

/// How the policy is conditioned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// FiLM layers on the instruction embedding.
    Film,
    /// Cross-attention: the instruction embedding queries the visual tokens.
    Xattn,
    /// FiLM on a one-hot skill id: no language.
    Onehot,
    /// Token concatenation: image-patch tokens and instruction tokens through a small
    /// transformer.
    Tokens,
}

impl Variant {
    /// Parses `film`, `xattn`, `onehot`, `tokens`.
    pub fn parse(s: &str) -> Option<Variant> {
        match s {
            "film" => Some(Variant::Film),
            "xattn" => Some(Variant::Xattn),
            "onehot" => Some(Variant::Onehot),
            "tokens" => Some(Variant::Tokens),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Film => "film",
            Variant::Xattn => "xattn",
            Variant::Onehot => "onehot",
            Variant::Tokens => "tokens",
        }
    }
}

/// What the network's head predicts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Head {
    /// The skill's next action: dx, dy, dz, dyaw bins, suction, terminate.
    #[default]
    Action,
    /// One logit: will the skill succeed from here (the affordance)?
    Value,
}

/// Starting sharpness of the keypoint softmax (added to a learned per-channel offset).
pub const SOFTMAX_START: f64 = 10.0;

/// Number of one-hot skill ids of the `onehot` variant.
pub const SKILL_IDS: usize = sayzen_schemas::vocab::TASK_KINDS.len();

/// Shape of a policy network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    /// Conditioning.
    pub variant: Variant,
    /// Image side in pixels (square).
    pub side: usize,
    /// Channels of the three conv blocks.
    pub channels: [usize; 3],
    /// Kernel sides of the three conv blocks (the first has stride 2, the others 1).
    #[serde(default = "default_kernels")]
    pub kernels: [usize; 3],
    /// Width of the hidden layers.
    pub hidden: usize,
    /// Width of the conditioning vector (384 for language, 3 × 384 with `words`,
    /// [`SKILL_IDS`] for one-hot).
    pub cond_dim: usize,
    /// The embeddings of the instructed object's colour word and kind word ("purple",
    /// "block") join the instruction's (`film` only): a colour seen on one kind of object
    /// is then the same input when it names the other kind.
    #[serde(default)]
    pub words: bool,
    /// A per-pixel colour detector asked for the colour word joins the object keypoint's
    /// map ([`super::word_maps`]; needs `words`).
    #[serde(default)]
    pub colour_map: bool,
    /// A detector on the depth image alone, asked for the kind word, joins the object
    /// keypoint's map ([`super::word_maps`]; needs `words`).
    #[serde(default)]
    pub kind_map: bool,
    /// Where the object has words, the colour and kind maps alone make the object
    /// keypoint's map: the trunk, whose conditioning holds the whole instruction, keeps
    /// it for a zone only (implies both maps).
    #[serde(default)]
    pub maps_alone: bool,
    /// The colour word reaches the network through the colour map alone: the trunk's
    /// FiLM layers see zeros in its slot, so an unseen pairing of a colour and a kind
    /// ("purple" + "block") is never one conditioning vector there (needs the colour
    /// map).
    #[serde(default)]
    pub colour_in_map_only: bool,
    /// A finer object keypoint on a crop of the full image around the trunk's, which
    /// takes the trunk's keypoint's place in the head's input ([`super::refine`]; needs
    /// the colour map).
    #[serde(default)]
    pub refine: bool,
    /// What the head predicts.
    #[serde(default)]
    pub head: Head,
}

fn default_kernels() -> [usize; 3] {
    [5, 3, 3]
}

impl PolicyConfig {
    /// The default network of `variant` for 64×64 images.
    pub fn new(variant: Variant) -> PolicyConfig {
        PolicyConfig {
            variant,
            side: 64,
            channels: [16, 16, 16],
            kernels: default_kernels(),
            hidden: 256,
            cond_dim: match variant {
                Variant::Onehot => SKILL_IDS,
                _ => crate::encoder::DIM,
            },
            words: false,
            colour_map: false,
            kind_map: false,
            maps_alone: false,
            colour_in_map_only: false,
            refine: false,
            head: Head::Action,
        }
    }

    /// `self` with the object's words in the conditioning or not ([`PolicyConfig::words`]):
    /// three embeddings instead of one (a one-hot conditioning stays as it is).
    pub fn with_words(self, words: bool) -> PolicyConfig {
        let base = PolicyConfig::new(self.variant).cond_dim;
        let language = self.variant != Variant::Onehot;
        PolicyConfig {
            words: words && language,
            cond_dim: if words && language { 3 * base } else { base },
            ..self
        }
    }

    /// `self` with the colour map or not ([`PolicyConfig::colour_map`]); it reads the
    /// colour word, so it stays off without the object's words.
    pub fn with_colour_map(self, colour_map: bool) -> PolicyConfig {
        PolicyConfig {
            colour_map: colour_map && self.words,
            ..self
        }
    }

    /// `self` with the kind map or not ([`PolicyConfig::kind_map`]); it reads the kind
    /// word, so it stays off without the object's words.
    pub fn with_kind_map(self, kind_map: bool) -> PolicyConfig {
        PolicyConfig {
            kind_map: kind_map && self.words,
            ..self
        }
    }

    /// `self` with [`PolicyConfig::colour_in_map_only`] or not; it stays off without the
    /// colour map.
    pub fn with_colour_in_map_only(self, only: bool) -> PolicyConfig {
        PolicyConfig {
            colour_in_map_only: only && self.colour_map,
            ..self
        }
    }

    /// `self` with [`PolicyConfig::refine`] or not; it stays off without the colour map.
    pub fn with_refine(self, refine: bool) -> PolicyConfig {
        PolicyConfig {
            refine: refine && self.colour_map,
            ..self
        }
    }

    /// `self` with [`PolicyConfig::maps_alone`] or not; with it, both maps (it needs the
    /// object's words).
    pub fn with_maps_alone(self, alone: bool) -> PolicyConfig {
        let alone = alone && self.words;
        PolicyConfig {
            maps_alone: alone,
            colour_map: self.colour_map || alone,
            kind_map: self.kind_map || alone,
            ..self
        }
    }

    /// The value network (affordance) beside this policy: the same trunk and
    /// conditioning, a value head.
    pub fn value(&self) -> PolicyConfig {
        PolicyConfig {
            head: Head::Value,
            ..self.clone()
        }
    }

    /// Width of the head's output: 4 × bins, then suction (2), then terminate (2); or
    /// one logit for a value head.
    pub fn outputs(&self) -> usize {
        match self.head {
            Head::Action => 4 * BINS + 4,
            Head::Value => 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_object_words_widen_a_language_conditioning_only() {
        let dim = crate::encoder::DIM;
        let film = PolicyConfig::new(Variant::Film);
        assert_eq!(film.clone().with_words(true).cond_dim, 3 * dim);
        assert_eq!(film.with_words(false).cond_dim, dim);
        // The recipe passes `words: false` for every other variant: one-hot keeps its ids.
        let onehot = PolicyConfig::new(Variant::Onehot).with_words(false);
        assert_eq!((onehot.cond_dim, onehot.words), (SKILL_IDS, false));
        let onehot = PolicyConfig::new(Variant::Onehot).with_words(true);
        assert_eq!((onehot.cond_dim, onehot.words), (SKILL_IDS, false));
    }

    #[test]
    fn the_word_maps_need_the_object_words() {
        let film = PolicyConfig::new(Variant::Film);
        assert!(
            film.clone()
                .with_words(true)
                .with_colour_map(true)
                .colour_map
        );
        assert!(
            !film
                .clone()
                .with_words(false)
                .with_colour_map(true)
                .colour_map
        );
        assert!(film.clone().with_words(true).with_kind_map(true).kind_map);
        assert!(!film.with_words(false).with_kind_map(true).kind_map);
        // Weights saved before the word maps read as without them.
        let mut json = serde_json::to_value(PolicyConfig::new(Variant::Film)).unwrap();
        json.as_object_mut().unwrap().remove("colour_map");
        json.as_object_mut().unwrap().remove("kind_map");
        json.as_object_mut().unwrap().remove("maps_alone");
        let back: PolicyConfig = serde_json::from_value(json).unwrap();
        assert!(!back.colour_map && !back.kind_map && !back.maps_alone);
        let alone = PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_maps_alone(true);
        assert!(alone.maps_alone && alone.colour_map && alone.kind_map);
        let wordless = PolicyConfig::new(Variant::Film).with_maps_alone(true);
        assert!(!wordless.maps_alone && !wordless.colour_map);
    }

    #[test]
    fn the_finer_keypoint_needs_the_colour_map() {
        let words = PolicyConfig::new(Variant::Film).with_words(true);
        assert!(!words.clone().with_refine(true).refine);
        assert!(words.with_colour_map(true).with_refine(true).refine);
        // Weights saved before it read as without it.
        let mut json = serde_json::to_value(PolicyConfig::new(Variant::Film)).unwrap();
        json.as_object_mut().unwrap().remove("refine");
        let back: PolicyConfig = serde_json::from_value(json).unwrap();
        assert!(!back.refine);
    }
}
