//! The skill policy: a small CNN over the RGB-D image plus proprioception, conditioned on
//! the instruction, with an RT-1-style discretised action head.
//!
//! ```text
//! image 4×64×64 + x, y ─ conv5×5/2 ─ FiLM ─ ReLU ─ conv1×1 ─ FiLM ─ ReLU ─ conv1×1 ─ FiLM
//!   ─ spatial softmax over 32×32 (x, y per channel; channel 0 ≈ the instruction's object) ┐
//! proprioception (7) ────────────────────┴ linear ─ FiLM ─ ReLU ─ linear ─ ReLU ─ head
//! head: dx, dy, dz, dyaw × 256 bins; suction (off, on); terminate (no, yes)
//! ```
//!
//! FiLM (Perez et al. 2018): per channel, `γ(c) · x + β(c)` with `γ = 1 + W_γ c`,
//! `β = W_β c`, both projections zero at start, so an untrained layer is the identity.
//! Variants behind [`Variant`]: `film` (conditioning `c` = the 384-d instruction
//! embedding); `xattn` (no FiLM: the embedding is the query of a 4-head attention over
//! the 32×32 visual tokens, whose attended features and expected positions join the
//! head's input with a 64-wide projection of the embedding); `tokens` (no FiLM: image-patch
//! tokens and instruction tokens through a small transformer, RT-2 / Gato style;
//! [`super::tokens`]); `onehot` (FiLM on a one-hot skill id instead of language: the
//! no-language baseline).
//!
//! Optional word maps (`PolicyConfig::colour_map`, `kind_map`, `maps_alone`): detectors
//! asked for the object's colour or kind word alone, whose logits join channel 0 before
//! the spatial softmax (`super::word_maps`); with `colour_in_map_only` the trunk's FiLM
//! layers do not see the colour word.
//!
//! Optional finer keypoint (`PolicyConfig::refine`, with the colour map): a second object
//! keypoint found at every pixel of a crop of the full image around the trunk's, which
//! takes the trunk's keypoint's place in the head's input (`super::refine`).
//!
//! Actions are discretised (256 bins per dimension, cross-entropy against a Gaussian-
//! smoothed target, σ = 1.5 bins): the expert's actions are multi-modal near the end of
//! a motion (saturated steps, then small corrections) and a classification head keeps
//! the modes apart where a regression head would average them.

use candle_core::{Device, Module, Result, Tensor, D};
use candle_nn::Linear;

use super::config::{PolicyConfig, Variant, SOFTMAX_START};
use super::film::Film;
use super::layers::{conv, linear, pixel_grid, spatial_softmax};
use super::refine::{Refine, Refined};
use super::tokens::TokenMixer;
use super::word_maps::WordMap;
use super::xattn::CrossAttention;
use crate::conv::Conv;
use crate::features::{BINS, CHANNELS, PROPRIO};
use crate::params::{Init, Params};

/// Width of the instruction's projection that joins the head's input in `xattn`.
const XATTN_LANGUAGE: usize = 64;

/// Where the network thinks the instruction's object is.
pub struct ObjectEstimate {
    /// Expected image position (B, 2) in [-1, 1].
    pub position: Tensor,
    /// Log-probability of each cell of the map it is read from (B, H·W), row-major.
    pub log_map: Tensor,
    /// Each word map's own log-probabilities (B, H·W) and whether each row had its word
    /// (B,), with [`PolicyConfig::colour_map`] and [`PolicyConfig::kind_map`].
    pub maps: Vec<(Tensor, Tensor)>,
    /// The finer keypoint on a crop, with [`PolicyConfig::refine`].
    pub refined: Option<Refined>,
}

impl ObjectEstimate {
    /// The best estimate there is: the finer keypoint where the network has one.
    pub fn best(&self) -> &Tensor {
        self.refined
            .as_ref()
            .map_or(&self.position, |r| &r.position)
    }
}

/// How the instruction enters the network: FiLM after every conv block and the first
/// hidden layer (`film`, `onehot`), a cross-attention over the visual tokens (`xattn`),
/// or a transformer over image and instruction tokens (`tokens`).
enum Conditioning {
    /// One FiLM per conv block, and one on the first hidden layer.
    Film { convs: Vec<Film>, hidden: Film },
    /// The instruction queries the last conv block's tokens, and a projection of it
    /// joins the head's input (without it the head cannot tell a pick from a place, or
    /// one zone from another: a zone has nothing in the image to attend to).
    CrossAttention(CrossAttention, Linear),
    /// Image-patch and instruction tokens through a small transformer.
    Tokens(TokenMixer),
}

/// A policy network.
pub struct Policy {
    cfg: PolicyConfig,
    convs: Vec<Conv>,
    conditioning: Conditioning,
    maps: Vec<WordMap>,
    refine: Option<Refine>,
    /// With [`PolicyConfig::colour_in_map_only`]: (1, cond_dim), zero in the colour
    /// word's slot, multiplied into the conditioning of the trunk's FiLM layers.
    trunk_mask: Option<Tensor>,
    fc1: Linear,
    fc2: Linear,
    head: Linear,
    grid: Tensor,
    coords: Tensor,
    temperature: Tensor,
}

/// What the head says, decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// Bins of dx, dy, dz, dyaw (the most likely).
    pub bins: [usize; 4],
    /// The expected bin of each (fractional).
    pub expected: [f32; 4],
    /// Probability that suction should be on.
    pub suction: f32,
    /// Probability that the skill is done.
    pub terminate: f32,
}

/// CoordConv: two constant channels, x and y in [-1, 1], beside a `side`² image.
fn coord_channels(side: usize, dev: &Device) -> Result<Tensor> {
    let s = side;
    let mut xy = Vec::with_capacity(2 * s * s);
    xy.extend((0..s * s).map(|i| ((i % s) as f32 + 0.5) / s as f32 * 2.0 - 1.0));
    xy.extend((0..s * s).map(|i| ((i / s) as f32 + 0.5) / s as f32 * 2.0 - 1.0));
    Tensor::from_vec(xy, (1, 2, s, s), dev)
}

/// Ones, with zeros in the colour word's slot of a `cond_dim` conditioning: what the
/// trunk's FiLM layers see when the colour word is the map's alone.
fn trunk_mask(cond_dim: usize, dev: &Device) -> Result<Tensor> {
    let dim = crate::encoder::DIM;
    let mask: Vec<f32> = (0..cond_dim)
        .map(|i| {
            if (dim..2 * dim).contains(&i) {
                0.0
            } else {
                1.0
            }
        })
        .collect();
    Tensor::from_vec(mask, (1, cond_dim), dev)
}

impl Policy {
    /// Builds the network of `cfg`, its parameters drawn from or read by `p`.
    pub fn new(cfg: &PolicyConfig, p: &mut Params) -> Result<Policy> {
        // Parameters are drawn in a fixed order (convs, FiLMs or attention, keypoint
        // temperature, hidden layers): the same seed gives the same network.
        let [c1, c2, c3] = cfg.channels;
        let convs = vec![
            conv(p, "conv1", CHANNELS + 2, c1, cfg.kernels[0], 2)?,
            conv(p, "conv2", c1, c2, cfg.kernels[1], 1)?,
            conv(p, "conv3", c2, c3, cfg.kernels[2], 1)?,
        ];
        let filmed = matches!(cfg.variant, Variant::Film | Variant::Onehot);
        let mut films = Vec::new();
        if filmed {
            for (i, c) in cfg.channels.iter().enumerate() {
                films.push(Film::new(p, &format!("film{}", i + 1), cfg.cond_dim, *c)?);
            }
        }
        let side = cfg.side / 2;
        let mut features = 2 * c3 + PROPRIO;
        let mixer = match cfg.variant {
            Variant::Tokens => {
                features += TokenMixer::features();
                Some(TokenMixer::new(p, c3, side, cfg.cond_dim)?)
            }
            _ => None,
        };
        let xattn = if cfg.variant != Variant::Xattn {
            None
        } else {
            let (heads, dim) = (4, 16);
            features += heads * (c3 + 2) + XATTN_LANGUAGE;
            let xa = CrossAttention::new(p, cfg.cond_dim, c3, heads, dim)?;
            Some((
                xa,
                linear(p, "xattn.language", cfg.cond_dim, XATTN_LANGUAGE)?,
            ))
        };
        // Sharpness of the keypoint softmax, per channel, learned. It starts high: conv
        // activations start small, and a near-uniform softmax gives every keypoint the
        // image centre and almost no gradient.
        // Learned in log space, so that it can grow by a large factor in a few hundred
        // steps. It is fixed when the network is built, from the parameter's value then:
        // a network trains at the sharpness it was built with while the optimiser moves
        // the parameter by its gradient there, and a network built again from the
        // trained parameters (its saved file; the recipe's evaluation, values and DAgger,
        // `SkillPolicy::from_params`) runs at the moved one. Measured (docs/SKILLS.md,
        // "Twenty-second session"): run 33 at the sharpness it trained with picks 86% of
        // held-out episodes, built again 94%; a sharpness learned in every forward pass
        // instead (run 37) 58%.
        let temperature = (p
            .get("keypoint_temperature", &[1, c3, 1], Init::Zeros)?
            .exp()?
            * SOFTMAX_START)?;
        let fc1 = linear(p, "fc1", features, cfg.hidden)?;
        let conditioning = match (xattn, mixer) {
            (Some((xa, language)), _) => Conditioning::CrossAttention(xa, language),
            (None, Some(m)) => Conditioning::Tokens(m),
            (None, None) => Conditioning::Film {
                convs: films,
                hidden: Film::new(p, "film_fc", cfg.cond_dim, cfg.hidden)?,
            },
        };
        let fc2 = linear(p, "fc2", cfg.hidden, cfg.hidden)?;
        let head = linear(p, "head", cfg.hidden, cfg.outputs())?;
        let grid = Tensor::from_vec(pixel_grid(side), (side * side, 2), p.device())?;
        let coords = coord_channels(cfg.side, p.device())?;
        // Drawn last, so that a network without it is the same for the same seed.
        let mut maps = Vec::new();
        if (cfg.colour_map || cfg.maps_alone) && cfg.words {
            maps.push(WordMap::colour(p)?);
        }
        if (cfg.kind_map || cfg.maps_alone) && cfg.words {
            maps.push(WordMap::kind(p)?);
        }
        // After the maps, for the same reason.
        let refine = if cfg.refine && cfg.colour_map && cfg.words {
            Some(Refine::new(p)?)
        } else {
            None
        };
        let trunk_mask = if cfg.colour_in_map_only && cfg.words {
            Some(trunk_mask(cfg.cond_dim, p.device())?)
        } else {
            None
        };
        Ok(Policy {
            cfg: cfg.clone(),
            convs,
            conditioning,
            maps,
            refine,
            trunk_mask,
            fc1,
            fc2,
            head,
            grid,
            coords,
            temperature,
        })
    }

    /// The network of `cfg` built again from trained `params`: what their saved file
    /// loads as. The keypoint sharpness is fixed when a network is built, so the network
    /// that trained still runs at its starting one ([`Policy::new`]).
    pub fn rebuilt(cfg: &PolicyConfig, params: &Params) -> Result<Policy> {
        Policy::new(cfg, &mut params.detached())
    }

    /// Its configuration.
    pub fn config(&self) -> &PolicyConfig {
        &self.cfg
    }

    /// Logits (B, outputs) for images (B, 4, side, side), proprioception (B, 7) and
    /// conditioning (B, cond_dim).
    pub fn forward(&self, image: &Tensor, proprio: &Tensor, cond: &Tensor) -> Result<Tensor> {
        Ok(self.forward_with_keypoints(image, proprio, cond)?.0)
    }

    /// Logits, and the network's own estimate (B, 2) of where the instruction's object is
    /// in the image: the first keypoint of the spatial softmax (film, onehot) or the
    /// expected position under the first attention head (xattn). Training pulls it
    /// towards the object's true image position (an auxiliary loss, privileged
    /// information used at training time only).
    pub fn forward_with_keypoints(
        &self,
        image: &Tensor,
        proprio: &Tensor,
        cond: &Tensor,
    ) -> Result<(Tensor, ObjectEstimate)> {
        self.forward_parts(image, proprio, cond, None)
    }

    /// [`Policy::forward_with_keypoints`], with keypoint 0 replaced by `given` (B, 2)
    /// when there is one: a diagnostic (the true object position in, to tell
    /// perception errors from control errors), never used by a shipped skill.
    pub fn forward_parts(
        &self,
        image: &Tensor,
        proprio: &Tensor,
        cond: &Tensor,
        given: Option<&Tensor>,
    ) -> Result<(Tensor, ObjectEstimate)> {
        let b = image.dim(0)?;
        let words = cond;
        let trunk_cond = match &self.trunk_mask {
            Some(m) => cond.broadcast_mul(m)?,
            None => cond.clone(),
        };
        let cond = &trunk_cond;
        let coords = self
            .coords
            .broadcast_as((b, 2, self.cfg.side, self.cfg.side))?;
        let mut x = Tensor::cat(&[image, &coords], 1)?;
        for (i, conv) in self.convs.iter().enumerate() {
            x = conv.forward(&x)?;
            if let Conditioning::Film { convs, .. } = &self.conditioning {
                if let Some(f) = convs.get(i) {
                    x = f.forward(&x, cond)?;
                }
            }
            // No ReLU before the spatial softmax: a channel that is negative everywhere
            // would be flat (its keypoint stuck at the image centre, with no gradient).
            if i + 1 < self.convs.len() {
                x = x.relu()?;
            }
        }
        let (x, maps, colour) = self.join_word_maps(x, image, words)?;
        let (mut points, mut log_map) = spatial_softmax(&x, &self.grid, &self.temperature)?;
        if let Some(g) = given {
            let c = points.dim(1)?;
            points = Tensor::cat(&[g, &points.narrow(1, 2, c - 2)?], 1)?;
        }
        let mut keypoint = points.narrow(1, 0, 2)?;
        // The finer keypoint takes the trunk's place in the head's input (a given one
        // stays).
        let mut refined = None;
        if let (Some(r), Some(colour)) = (&self.refine, &colour) {
            let found = r.forward(image, colour, words, &keypoint)?;
            if given.is_none() {
                let c = points.dim(1)?;
                points = Tensor::cat(&[&found.position, &points.narrow(1, 2, c - 2)?], 1)?;
            }
            refined = Some(found);
        }
        let mut feats = vec![points, proprio.clone()];
        if let Conditioning::CrossAttention(xa, language) = &self.conditioning {
            let (b, c, h, w) = x.dims4()?;
            let tokens = x.reshape((b, c, h * w))?.transpose(1, 2)?.contiguous()?;
            let (attended, head0) = xa.forward(&tokens, cond, &self.grid)?;
            // Head 0's expected position: after its C attended features.
            keypoint = attended.narrow(1, c, 2)?;
            log_map = head0;
            feats.push(attended);
            feats.push(language.forward(cond)?);
        }
        if let Conditioning::Tokens(mixer) = &self.conditioning {
            let (mixed, position, map) = mixer.forward(&x, cond)?;
            keypoint = position;
            log_map = map;
            feats.push(mixed);
        }
        let mut h = self.fc1.forward(&Tensor::cat(&feats, 1)?)?;
        if let Conditioning::Film { hidden, .. } = &self.conditioning {
            h = hidden.forward(&h, cond)?;
        }
        let h = self.fc2.forward(&h.relu()?)?.relu()?;
        Ok((
            self.head.forward(&h)?,
            ObjectEstimate {
                position: keypoint,
                log_map,
                maps,
                refined,
            },
        ))
    }

    /// The trunk's last map `x` with the word maps' logits joined to channel 0 (which
    /// they alone make with `maps_alone`, where the object has words); each map's own
    /// log-probabilities and whether its word was given; the colour map's logits.
    #[allow(clippy::type_complexity)]
    fn join_word_maps(
        &self,
        mut x: Tensor,
        image: &Tensor,
        words: &Tensor,
    ) -> Result<(Tensor, Vec<(Tensor, Tensor)>, Option<Tensor>)> {
        let mut maps = Vec::new();
        if self.maps.is_empty() {
            return Ok((x, maps, None));
        }
        let b = x.dim(0)?;
        let outs = self
            .maps
            .iter()
            .map(|m| m.forward(image, words))
            .collect::<Result<Vec<_>>>()?;
        let colour = self.cfg.colour_map.then(|| outs[0].logits.clone());
        let mut first = x.narrow(1, 0, 1)?;
        if self.cfg.maps_alone {
            // Where the object has words, the maps alone locate it; a zone keeps the
            // trunk's channel.
            let worded = outs[0].given.reshape((b, 1, 1, 1))?;
            first = first.broadcast_mul(&(1.0 - worded)?)?;
        }
        let sharpness = self.temperature.narrow(1, 0, 1)?.squeeze(2)?;
        for out in outs {
            first = (first + &out.logits)?;
            let sharp = out.logits.flatten_from(1)?.broadcast_mul(&sharpness)?;
            maps.push((candle_nn::ops::log_softmax(&sharp, D::Minus1)?, out.given));
        }
        let c = x.dim(1)?;
        x = Tensor::cat(&[&first, &x.narrow(1, 1, c - 1)?], 1)?;
        Ok((x, maps, colour))
    }

    /// Decodes logits (B, outputs) into one decision per row.
    pub fn decode(logits: &Tensor) -> Result<Vec<Decision>> {
        let b = logits.dim(0)?;
        let deltas = logits.narrow(1, 0, 4 * BINS)?.reshape((b, 4, BINS))?;
        let bins = deltas.argmax(D::Minus1)?.to_vec2::<u32>()?;
        let index = Tensor::arange(0f32, BINS as f32, logits.device())?;
        let expected = candle_nn::ops::softmax_last_dim(&deltas.contiguous()?)?
            .broadcast_mul(&index)?
            .sum(D::Minus1)?
            .to_vec2::<f32>()?;
        let probs = |start: usize| -> Result<Vec<f32>> {
            let p = candle_nn::ops::softmax_last_dim(&logits.narrow(1, start, 2)?.contiguous()?)?;
            p.narrow(1, 1, 1)?.squeeze(1)?.to_vec1::<f32>()
        };
        let suction = probs(4 * BINS)?;
        let terminate = probs(4 * BINS + 2)?;
        Ok((0..b)
            .map(|i| Decision {
                bins: [
                    bins[i][0] as usize,
                    bins[i][1] as usize,
                    bins[i][2] as usize,
                    bins[i][3] as usize,
                ],
                expected: [
                    expected[i][0],
                    expected[i][1],
                    expected[i][2],
                    expected[i][3],
                ],
                suction: suction[i],
                terminate: terminate[i],
            })
            .collect())
    }
}
