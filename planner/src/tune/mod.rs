//! Teaching the planner's language model the plan format: a low-rank adapter (LoRA)
//! trained on generated plans ([`crate::corpus`]), the loss on the plan's tokens only.
//!
//! Pure and seeded: the same weights, examples and settings give the same adapter (the
//! adapter's initial values and the batch order come from the seed; candle's CPU
//! products and sums run in a fixed order).

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::corpus::Example;
use crate::llm::{Llm, LlmError};
use crate::model::Weights;
use crate::prompt::Format;

mod forward;

pub use crate::adapter::{Adapter, AdapterError, TARGETS};
pub use forward::Attention;
use forward::{LayerLora, Lora, Packed};

/// Training settings.
#[derive(Clone, Debug)]
pub struct TuneConfig {
    /// Optimiser steps.
    pub steps: usize,
    /// Rank of each update.
    pub rank: usize,
    /// `alpha`: each update is scaled by alpha / rank.
    pub alpha: f64,
    /// Peak learning rate (AdamW), after a linear warm-up, decaying linearly to a tenth.
    pub lr: f64,
    /// Warm-up steps.
    pub warmup: usize,
    /// Tokens packed into one batch after the shared preamble (sequences are not split).
    pub batch_tokens: usize,
    /// How many of the top layers get an adapter (the backward stops below them).
    pub layers: usize,
    /// Seed of the initial values and the batch order.
    pub seed: u64,
    /// How each batch's attention is computed (the same values either way).
    pub attention: Attention,
}

impl Default for TuneConfig {
    fn default() -> Self {
        TuneConfig {
            steps: 200,
            rank: 8,
            alpha: 16.0,
            lr: 2e-3,
            warmup: 20,
            batch_tokens: 640,
            layers: 16,
            seed: 0,
            attention: Attention::Blocks,
        }
    }
}

/// One training sequence: the step prompt and the gold plan as tokens (the preamble is
/// the batch's, shared); the tokens from `first_target` on are the plan's, the ones the
/// loss is on.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// Its tokens.
    pub tokens: Vec<u32>,
    /// The first token the loss is on.
    pub first_target: usize,
}

/// The plan of `plan` as the model writes it after `Robot: 1.`:
/// ` pick up the red block, 2. place it in the green bowl, 3. done.`
pub fn plan_text(plan: &[String]) -> String {
    let mut s = String::new();
    for (i, step) in plan.iter().enumerate() {
        if i > 0 {
            s.push_str(&format!(", {}.", i + 1));
        }
        s.push_str(&format!(" {step}"));
    }
    s.push('.');
    s
}

/// An example as a training sequence in `format` (the prompt exactly as the planner
/// builds it before the first step, after the preamble).
pub fn sequence(llm: &Llm, format: Format, ex: &Example) -> Result<Sequence, LlmError> {
    let prompt = format.step_prompt(&ex.objects, &ex.instruction, &[]);
    let mut tokens = llm.tokenize(&prompt)?;
    let whole = llm.tokenize(&format!("{prompt}{}", plan_text(&ex.plan)))?;
    // The plan's tokens as the prompt's continuation; when the tokenizer joins across
    // the boundary, the two tokenised apart (as the scorer does).
    let plan = match whole.strip_prefix(tokens.as_slice()) {
        Some(rest) => rest.to_vec(),
        None => llm.tokenize(&plan_text(&ex.plan))?,
    };
    let first_target = tokens.len();
    tokens.extend(plan);
    Ok(Sequence {
        tokens,
        first_target,
    })
}

/// Packs `seqs` after one shared `head` (the preamble) into one batch, as the planner
/// runs them: the head causally from position 0, each sequence after it (positions from
/// the head's length) attending to the head and causally to itself only.
fn pack(head: &[u32], seqs: &[&Sequence], attention: Attention) -> Packed {
    let h = head.len();
    let m: usize = h + seqs.iter().map(|s| s.tokens.len()).sum::<usize>();
    let mut p = Packed {
        tokens: head.to_vec(),
        positions: (0..h as u32).collect(),
        mask: vec![f32::NEG_INFINITY; m * m],
        rows: Vec::new(),
        targets: Vec::new(),
        head: h,
        segments: Vec::new(),
        attention,
    };
    for i in 0..h {
        p.mask[i * m..i * m + i + 1].fill(0.0);
    }
    let mut at = h;
    for s in seqs {
        let n = s.tokens.len();
        for i in 0..n {
            let row = &mut p.mask[(at + i) * m..(at + i + 1) * m];
            row[..h].fill(0.0);
            row[at..at + i + 1].fill(0.0);
            if i >= s.first_target.max(1) {
                p.rows.push((at + i - 1) as u32);
                p.targets.push(s.tokens[i]);
            }
        }
        p.tokens.extend(&s.tokens);
        p.positions.extend(h as u32..(h + n) as u32);
        p.segments.push((at, n));
        at += n;
    }
    p
}

/// Batches of at most `tokens` tokens (a longer sequence alone), in an order drawn by
/// `rng`.
fn batches(seqs: &[Sequence], tokens: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..seqs.len()).collect();
    order.shuffle(rng);
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut len = 0;
    for i in order {
        let n = seqs[i].tokens.len();
        match out.last_mut() {
            Some(b) if len + n <= tokens => {
                b.push(i);
                len += n;
            }
            _ => {
                out.push(vec![i]);
                len = n;
            }
        }
    }
    out
}

/// What one optimiser step did.
#[derive(Clone, Debug)]
pub struct StepLog {
    /// Step number, from 1.
    pub step: usize,
    /// Mean cross-entropy of the batch's plan tokens before the step.
    pub loss: f64,
    /// Plan tokens in the batch.
    pub targets: usize,
    /// The learning rate used.
    pub lr: f64,
}

/// The first adapted layer for `cfg` on `w`.
fn first_layer(w: &Weights, cfg: &TuneConfig) -> usize {
    w.layers.len().saturating_sub(cfg.layers.max(1))
}

fn init(w: &Weights, cfg: &TuneConfig) -> candle_core::Result<Vec<LayerLora>> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let dev = Device::Cpu;
    let mut out = Vec::new();
    for l in &w.layers[first_layer(w, cfg)..] {
        let mats = [&l.wqkv, &l.wo, &l.gate_up, &l.down];
        let mut one = |m: &Tensor| -> candle_core::Result<Lora> {
            let (din, dout) = m.dims2()?;
            let bound = 1.0 / (din as f32).sqrt();
            let a: Vec<f32> = (0..din * cfg.rank)
                .map(|_| rng.gen_range(-bound..bound))
                .collect();
            Ok(Lora {
                a: Var::from_tensor(&Tensor::from_vec(a, (din, cfg.rank), &dev)?)?,
                b: Var::zeros((cfg.rank, dout), DType::F32, &dev)?,
            })
        };
        out.push([one(mats[0])?, one(mats[1])?, one(mats[2])?, one(mats[3])?]);
    }
    Ok(out)
}

fn lr_at(cfg: &TuneConfig, step: usize) -> f64 {
    if step < cfg.warmup {
        return cfg.lr * (step + 1) as f64 / cfg.warmup as f64;
    }
    let left = (cfg.steps.saturating_sub(step)) as f64 / (cfg.steps - cfg.warmup).max(1) as f64;
    cfg.lr * (0.1 + 0.9 * left)
}

/// Trains an adapter for `llm` on `train`, calling `on_step` after each step; the
/// adapter records `format` and `info` (its base model's hash is the caller's to set).
pub fn train(
    llm: &Llm,
    train: &[Sequence],
    format: Format,
    cfg: &TuneConfig,
    on_step: &mut dyn FnMut(&StepLog),
) -> Result<Adapter, LlmError> {
    if train.is_empty() || cfg.steps == 0 || cfg.rank == 0 {
        return Err(LlmError::Empty(
            "nothing to train: no examples, steps or rank",
        ));
    }
    let w = llm.weights();
    let scale = cfg.alpha / cfg.rank as f64;
    let adapters = init(w, cfg)?;
    let first = first_layer(w, cfg);
    let ad = forward::Adapted {
        layers: &adapters,
        first,
        scale,
    };
    let head = llm.tokenize_start(format.preamble())?;
    let vars: Vec<Var> = adapters
        .iter()
        .flat_map(|l| l.iter().flat_map(|x| [x.a.clone(), x.b.clone()]))
        .collect();
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: cfg.lr,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x005e_ed0f_ba7c);
    let mut queue: Vec<Vec<usize>> = Vec::new();
    for step in 0..cfg.steps {
        if queue.is_empty() {
            queue = batches(train, cfg.batch_tokens, &mut rng);
            queue.reverse();
        }
        let idx = queue.pop().unwrap_or_default();
        let seqs: Vec<&Sequence> = idx.iter().map(|&i| &train[i]).collect();
        let lr = lr_at(cfg, step);
        opt.set_learning_rate(lr);
        let batch = pack(&head, &seqs, cfg.attention);
        let loss = forward::loss(w, ad, &batch)?;
        opt.backward_step(&loss)?;
        on_step(&StepLog {
            step: step + 1,
            loss: loss.to_scalar::<f32>()? as f64,
            targets: batch.targets.len(),
            lr,
        });
    }
    let layers = adapters
        .iter()
        .map(|l| {
            l.iter()
                .map(|x| Ok((x.a.as_tensor().copy()?, x.b.as_tensor().copy()?)))
                .collect::<candle_core::Result<Vec<_>>>()
        })
        .collect::<candle_core::Result<Vec<_>>>()?;
    let mut info = HashMap::new();
    info.insert("seed".into(), cfg.seed.to_string());
    info.insert("steps".into(), cfg.steps.to_string());
    info.insert("alpha".into(), cfg.alpha.to_string());
    info.insert("lr".into(), cfg.lr.to_string());
    Ok(Adapter {
        rank: cfg.rank,
        scale,
        first_layer: first,
        base_sha256: String::new(),
        format: format.name().into(),
        info,
        layers,
    })
}

/// The mean cross-entropy of `seqs`' plan tokens under `llm` as it is (with whatever
/// adapter it has merged) after `format`'s preamble, in batches of `batch_tokens`, the
/// attention computed as `attention` says.
pub fn mean_loss(
    llm: &Llm,
    format: Format,
    seqs: &[Sequence],
    batch_tokens: usize,
    attention: Attention,
) -> Result<f64, LlmError> {
    let w = llm.weights();
    let head = llm.tokenize_start(format.preamble())?;
    let base = forward::Adapted {
        layers: &[],
        first: 0,
        scale: 0.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut sum, mut n) = (0.0, 0usize);
    for b in batches(seqs, batch_tokens, &mut rng) {
        let seqs: Vec<&Sequence> = b.iter().map(|&i| &seqs[i]).collect();
        let batch = pack(&head, &seqs, attention);
        let l = forward::loss(w, base, &batch)?.to_scalar::<f32>()? as f64;
        sum += l * batch.targets.len() as f64;
        n += batch.targets.len();
    }
    Ok(if n == 0 { 0.0 } else { sum / n as f64 })
}

#[cfg(test)]
mod tests;
