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
//! head's input); `onehot` (FiLM on a one-hot skill id instead of language: the
//! no-language baseline).
//!
//! Actions are discretised (256 bins per dimension, cross-entropy against a Gaussian-
//! smoothed target, σ = 1.5 bins): the expert's actions are multi-modal near the end of
//! a motion (saturated steps, then small corrections) and a classification head keeps
//! the modes apart where a regression head would average them.

use candle_core::{DType, Module, Result, Tensor, D};
use candle_nn::Linear;

use crate::conv::Conv;
use serde::{Deserialize, Serialize};

use crate::features::{BINS, CHANNELS, PROPRIO};
use crate::params::{Init, Params};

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
}

impl Variant {
    /// Parses `film`, `xattn`, `onehot`.
    pub fn parse(s: &str) -> Option<Variant> {
        match s {
            "film" => Some(Variant::Film),
            "xattn" => Some(Variant::Xattn),
            "onehot" => Some(Variant::Onehot),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Film => "film",
            Variant::Xattn => "xattn",
            Variant::Onehot => "onehot",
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
pub const SKILL_IDS: usize = 4;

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
    /// Width of the conditioning vector (384 for language, [`SKILL_IDS`] for one-hot).
    pub cond_dim: usize,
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
            head: Head::Action,
        }
    }

    /// The value network (affordance) beside the policy of `variant`: the same trunk.
    pub fn value(variant: Variant) -> PolicyConfig {
        PolicyConfig {
            head: Head::Value,
            ..PolicyConfig::new(variant)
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

/// `γ(c) · x + β(c)` per channel.
struct Film {
    gamma: Linear,
    beta: Linear,
}

impl Film {
    fn new(p: &mut Params, name: &str, cond: usize, channels: usize) -> Result<Film> {
        let lin = |p: &mut Params, part: &str| -> Result<Linear> {
            let w = p.get(
                &format!("{name}.{part}.weight"),
                &[channels, cond],
                Init::Zeros,
            )?;
            let b = p.get(&format!("{name}.{part}.bias"), &[channels], Init::Zeros)?;
            Ok(Linear::new(w, Some(b)))
        };
        Ok(Film {
            gamma: lin(p, "gamma")?,
            beta: lin(p, "beta")?,
        })
    }

    /// `x` is (B, C, H, W) or (B, C); `cond` is (B, D).
    fn forward(&self, x: &Tensor, cond: &Tensor) -> Result<Tensor> {
        let mut g = (self.gamma.forward(cond)? + 1.0)?;
        let mut b = self.beta.forward(cond)?;
        if x.rank() == 4 {
            g = g.unsqueeze(2)?.unsqueeze(3)?;
            b = b.unsqueeze(2)?.unsqueeze(3)?;
        }
        x.broadcast_mul(&g)?.broadcast_add(&b)
    }
}

fn linear(p: &mut Params, name: &str, inp: usize, out: usize) -> Result<Linear> {
    let w = p.get(&format!("{name}.weight"), &[out, inp], Init::FanIn(inp))?;
    let b = p.get(&format!("{name}.bias"), &[out], Init::FanIn(inp))?;
    Ok(Linear::new(w, Some(b)))
}

fn conv(
    p: &mut Params,
    name: &str,
    inp: usize,
    out: usize,
    k: usize,
    stride: usize,
) -> Result<Conv> {
    let fan_in = inp * k * k;
    let w = p.get(
        &format!("{name}.weight"),
        &[out, inp, k, k],
        Init::FanIn(fan_in),
    )?;
    let b = p.get(&format!("{name}.bias"), &[out], Init::FanIn(fan_in))?;
    Conv::new(w, b, stride)
}

/// Softmax over each channel's pixels, then the expected (x, y) in [-1, 1]: (B, C, H, W)
/// to (B, 2C); also channel 0's log-probabilities over the pixels (B, H·W).
fn spatial_softmax(x: &Tensor, grid: &Tensor, temperature: &Tensor) -> Result<(Tensor, Tensor)> {
    let (b, c, h, w) = x.dims4()?;
    let logits = x.reshape((b, c, h * w))?.broadcast_mul(temperature)?;
    // `softmax`, not `softmax_last_dim`: the latter is a fused kernel without a backward
    // pass, and gradient would silently stop here (it did: the image went unlearned).
    let probs = candle_nn::ops::softmax(&logits, D::Minus1)?;
    let log_map = candle_nn::ops::log_softmax(&logits.narrow(1, 0, 1)?.squeeze(1)?, D::Minus1)?;
    // grid: (H·W, 2) → (B, C, 2)
    Ok((probs.broadcast_matmul(grid)?.reshape((b, 2 * c))?, log_map))
}

/// Pixel centres of a `side`×`side` map in [-1, 1], row-major, (x, y) each: x to the
/// right, y down the image.
fn pixel_grid(side: usize) -> Vec<f32> {
    let mut g = Vec::with_capacity(side * side * 2);
    for row in 0..side {
        for col in 0..side {
            g.push((col as f32 + 0.5) / side as f32 * 2.0 - 1.0);
            g.push((row as f32 + 0.5) / side as f32 * 2.0 - 1.0);
        }
    }
    g
}

/// Where the network thinks the instruction's object is.
pub struct ObjectEstimate {
    /// Expected image position (B, 2) in [-1, 1].
    pub position: Tensor,
    /// Log-probability of each cell of the map it is read from (B, H·W), row-major.
    pub log_map: Tensor,
}

/// The 4-head cross-attention of the `xattn` variant.
struct CrossAttention {
    query: Linear,
    key: Linear,
    heads: usize,
    dim: usize,
}

impl CrossAttention {
    /// `tokens` (B, N, C), `cond` (B, D), `grid` (N, 2) → (B, heads·(C + 2)), and head
    /// 0's log-attention (B, N).
    fn forward(&self, tokens: &Tensor, cond: &Tensor, grid: &Tensor) -> Result<(Tensor, Tensor)> {
        let (b, n, _) = tokens.dims3()?;
        let q = self
            .query
            .forward(cond)?
            .reshape((b, self.heads, self.dim))?; // (B, h, d)
        let k = self
            .key
            .forward(tokens)?
            .reshape((b, n, self.heads, self.dim))?
            .transpose(1, 2)?
            .contiguous()?; // (B, h, N, d)
        let scores = k
            .matmul(&q.unsqueeze(3)?)?
            .squeeze(3)?
            .affine(1.0 / (self.dim as f64).sqrt(), 0.0)?
            .contiguous()?; // (B, h, N)
        let att = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let log_map = candle_nn::ops::log_softmax(&scores.narrow(1, 0, 1)?.squeeze(1)?, D::Minus1)?;
        let values = att.matmul(tokens)?; // (B, h, C)
        let pos = att.broadcast_matmul(grid)?; // (B, h, 2)
        Ok((Tensor::cat(&[values, pos], 2)?.flatten_from(1)?, log_map))
    }
}

/// A policy network.
pub struct Policy {
    cfg: PolicyConfig,
    convs: Vec<Conv>,
    films: Vec<Film>,
    xattn: Option<CrossAttention>,
    fc1: Linear,
    film_fc: Option<Film>,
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

impl Policy {
    /// Builds the network of `cfg`, its parameters drawn from or read by `p`.
    pub fn new(cfg: &PolicyConfig, p: &mut Params) -> Result<Policy> {
        let [c1, c2, c3] = cfg.channels;
        let convs = vec![
            conv(p, "conv1", CHANNELS + 2, c1, cfg.kernels[0], 2)?,
            conv(p, "conv2", c1, c2, cfg.kernels[1], 1)?,
            conv(p, "conv3", c2, c3, cfg.kernels[2], 1)?,
        ];
        let filmed = cfg.variant != Variant::Xattn;
        let mut films = Vec::new();
        if filmed {
            for (i, c) in cfg.channels.iter().enumerate() {
                films.push(Film::new(p, &format!("film{}", i + 1), cfg.cond_dim, *c)?);
            }
        }
        let side = cfg.side / 2;
        let mut features = 2 * c3 + PROPRIO;
        let xattn = if filmed {
            None
        } else {
            let (heads, dim) = (4, 16);
            features += heads * (c3 + 2);
            Some(CrossAttention {
                query: linear(p, "xattn.query", cfg.cond_dim, heads * dim)?,
                key: linear(p, "xattn.key", c3, heads * dim)?,
                heads,
                dim,
            })
        };
        // Sharpness of the keypoint softmax, per channel, learned. It starts high: conv
        // activations start small, and a near-uniform softmax gives every keypoint the
        // image centre and almost no gradient.
        // Learned in log space, so that it can grow by a large factor in a few hundred
        // steps.
        let temperature = (p
            .get("keypoint_temperature", &[1, c3, 1], Init::Zeros)?
            .exp()?
            * SOFTMAX_START)?;
        let fc1 = linear(p, "fc1", features, cfg.hidden)?;
        let film_fc = if filmed {
            Some(Film::new(p, "film_fc", cfg.cond_dim, cfg.hidden)?)
        } else {
            None
        };
        let fc2 = linear(p, "fc2", cfg.hidden, cfg.hidden)?;
        let head = linear(p, "head", cfg.hidden, cfg.outputs())?;
        let grid = Tensor::from_vec(pixel_grid(side), (side * side, 2), p.device())?;
        // CoordConv: two constant channels, x and y in [-1, 1], beside the image.
        let s = cfg.side;
        let mut xy = Vec::with_capacity(2 * s * s);
        xy.extend((0..s * s).map(|i| ((i % s) as f32 + 0.5) / s as f32 * 2.0 - 1.0));
        xy.extend((0..s * s).map(|i| ((i / s) as f32 + 0.5) / s as f32 * 2.0 - 1.0));
        let coords = Tensor::from_vec(xy, (1, 2, s, s), p.device())?;
        Ok(Policy {
            cfg: cfg.clone(),
            convs,
            films,
            xattn,
            fc1,
            film_fc,
            fc2,
            head,
            grid,
            coords,
            temperature,
        })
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
        let coords = self
            .coords
            .broadcast_as((b, 2, self.cfg.side, self.cfg.side))?;
        let mut x = Tensor::cat(&[image, &coords], 1)?;
        for (i, conv) in self.convs.iter().enumerate() {
            x = conv.forward(&x)?;
            if let Some(f) = self.films.get(i) {
                x = f.forward(&x, cond)?;
            }
            // No ReLU before the spatial softmax: a channel that is negative everywhere
            // would be flat (its keypoint stuck at the image centre, with no gradient).
            if i + 1 < self.convs.len() {
                x = x.relu()?;
            }
        }
        let (mut points, mut log_map) = spatial_softmax(&x, &self.grid, &self.temperature)?;
        if let Some(g) = given {
            let c = points.dim(1)?;
            points = Tensor::cat(&[g, &points.narrow(1, 2, c - 2)?], 1)?;
        }
        let mut keypoint = points.narrow(1, 0, 2)?;
        let mut feats = vec![points, proprio.clone()];
        if let Some(xa) = &self.xattn {
            let (b, c, h, w) = x.dims4()?;
            let tokens = x.reshape((b, c, h * w))?.transpose(1, 2)?.contiguous()?;
            let (attended, head0) = xa.forward(&tokens, cond, &self.grid)?;
            // Head 0's expected position: after its C attended features.
            keypoint = attended.narrow(1, c, 2)?;
            log_map = head0;
            feats.push(attended);
        }
        let mut h = self.fc1.forward(&Tensor::cat(&feats, 1)?)?;
        if let Some(f) = &self.film_fc {
            h = f.forward(&h, cond)?;
        }
        let h = self.fc2.forward(&h.relu()?)?.relu()?;
        Ok((
            self.head.forward(&h)?,
            ObjectEstimate {
                position: keypoint,
                log_map,
            },
        ))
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

/// Training targets of a batch.
pub struct Targets {
    /// Smoothed bin distributions (B, 4, BINS).
    pub bins: Tensor,
    /// Suction on (1) or off (0), (B,).
    pub suction: Tensor,
    /// Done (1) or not (0), (B,).
    pub terminate: Tensor,
    /// The task's object in the image, (B, 2) in [-1, 1].
    pub target: Tensor,
    /// 1 where `target` is known (B,).
    pub target_mask: Tensor,
}

/// Weight of the auxiliary keypoint loss.
pub const KEYPOINT_WEIGHT: f64 = 10.0;

/// Smoothing of the bin targets, in bins.
pub const LABEL_SIGMA: f64 = 1.5;

/// A Gaussian bump around `bin`, normalised, written into `out` (BINS values).
pub fn smooth_label(bin: usize, out: &mut [f32]) {
    let mut sum = 0.0;
    for (j, o) in out.iter_mut().enumerate() {
        let d = j as f64 - bin as f64;
        let v = if d.abs() > 4.0 * LABEL_SIGMA {
            0.0
        } else {
            (-0.5 * (d / LABEL_SIGMA).powi(2)).exp()
        };
        *o = v as f32;
        sum += v;
    }
    for o in out.iter_mut() {
        *o /= sum as f32;
    }
}

/// The loss parts of a batch.
pub struct Loss {
    /// Sum of the parts, to minimise.
    pub total: Tensor,
    /// Cross-entropy of the four action dimensions (mean).
    pub action: f32,
    /// Cross-entropy of suction.
    pub suction: f32,
    /// Cross-entropy of terminate.
    pub terminate: f32,
    /// Mean squared image-position error of the keypoint (0 without keypoints).
    pub keypoint: f32,
    /// Cross-entropy of the object map against its target (0 without keypoints).
    pub map: f32,
}

/// Binary cross-entropy of a value head's logits (B, 1) against labels (B,) in {0, 1}:
/// `softplus(z) − y·z`, written stably as `max(z, 0) + ln(1 + e^−|z|) − y·z`.
pub fn value_loss(logits: &Tensor, labels: &Tensor) -> Result<Tensor> {
    let z = logits.squeeze(1)?;
    let softplus = (z.relu()? + (z.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    (softplus - (labels * &z)?)?.mean_all()
}

/// Cross-entropy of the head's logits against `t`.
pub fn loss(logits: &Tensor, t: &Targets) -> Result<Loss> {
    loss_with_keypoints(logits, None, t)
}

/// Width of the Gaussian the object map is trained towards, in cells of the map.
pub const MAP_SIGMA: f64 = 1.0;

/// Normalised Gaussian bumps (B, side²) around `target` (B, 2) on a `side`×`side` map:
/// what the object map should look like.
pub fn target_maps(target: &Tensor, side: usize) -> Result<Tensor> {
    let grid = Tensor::from_vec(pixel_grid(side), (1, side * side, 2), target.device())?;
    let d2 = grid
        .broadcast_sub(&target.unsqueeze(1)?)?
        .sqr()?
        .sum(D::Minus1)?; // (B, N)
    let cell = 2.0 / side as f64;
    let logits = (d2 * (-0.5 / (MAP_SIGMA * cell).powi(2)))?;
    candle_nn::ops::softmax_last_dim(&logits)
}

/// [`loss`], plus the object estimate's losses where the object's position is known:
/// the cross-entropy of its map against a Gaussian around the true position
/// ([`MAP_SIGMA`]), and [`KEYPOINT_WEIGHT`] × the squared error of its expected
/// position. The map's cross-entropy is the dense signal (every cell is told whether it
/// is the object); the squared error alone lets the estimate settle between two blobs.
pub fn loss_with_keypoints(
    logits: &Tensor,
    estimate: Option<&ObjectEstimate>,
    t: &Targets,
) -> Result<Loss> {
    let b = logits.dim(0)?;
    let deltas = logits.narrow(1, 0, 4 * BINS)?.reshape((b, 4, BINS))?;
    let logp = candle_nn::ops::log_softmax(&deltas, D::Minus1)?;
    let action = (logp * &t.bins)?.sum(D::Minus1)?.mean_all()?.neg()?;
    let suction = candle_nn::loss::cross_entropy(&logits.narrow(1, 4 * BINS, 2)?, &t.suction)?;
    let terminate =
        candle_nn::loss::cross_entropy(&logits.narrow(1, 4 * BINS + 2, 2)?, &t.terminate)?;
    let mut total = ((&action * 4.0)? + &suction + (&terminate * 2.0)?)?;
    let scalar = |t: &Tensor| -> Result<f32> { t.to_dtype(DType::F32)?.to_scalar::<f32>() };
    let (mut keypoint, mut map) = (0.0, 0.0);
    if let Some(e) = estimate {
        let known = t.target_mask.sum_all()?.to_scalar::<f32>()?;
        if known > 0.0 {
            let err = (&e.position - &t.target)?.sqr()?.sum(D::Minus1)?; // (B,)
            let kp = ((err * &t.target_mask)?.sum_all()? / known as f64)?;
            let side = (e.log_map.dim(1)? as f64).sqrt().round() as usize;
            let want = target_maps(&t.target, side)?;
            let ce = (want * &e.log_map)?.sum(D::Minus1)?.neg()?; // (B,)
            let ce = ((ce * &t.target_mask)?.sum_all()? / known as f64)?;
            keypoint = scalar(&kp)?;
            map = scalar(&ce)?;
            total = (total + (kp * KEYPOINT_WEIGHT)? + ce)?;
        }
    }
    Ok(Loss {
        action: scalar(&action)?,
        suction: scalar(&suction)?,
        terminate: scalar(&terminate)?,
        keypoint,
        map,
        total,
    })
}
