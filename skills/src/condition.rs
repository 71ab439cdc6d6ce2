//! A policy's conditioning vector: the instruction's embedding and its object's words, or
//! the one-hot skill id, laid out one way for rollouts and training batches alike.

use candle_core::Result;
use sayzen_sim::experts::Task;

use crate::policy::{PolicyConfig, Variant, SKILL_IDS};

/// The one-hot id of a task for the `onehot` variant: the kind of motion, not its object.
pub fn skill_id(task: &Task) -> usize {
    task.kind().id()
}

/// The words of `task`'s object that join the instruction with
/// [`PolicyConfig::words`]: its colour and its kind ("purple", "block"); none for a zone.
pub fn object_words(task: &Task) -> Option<[&str; 2]> {
    let mut words = task.object()?.split_whitespace();
    Some([words.next()?, words.next()?])
}

/// The conditioning vector of a `cfg` network for `task` said as `text`, with `embed`
/// the instruction encoder: the text's embedding, followed with `words` by those of
/// [`object_words`] (zeros for a zone); or the one-hot skill id for `onehot`.
pub fn condition(
    cfg: &PolicyConfig,
    task: &Task,
    text: &str,
    mut embed: impl FnMut(&str) -> Result<Vec<f32>>,
) -> Result<Vec<f32>> {
    let mut cond = Vec::with_capacity(cfg.cond_dim);
    if cfg.variant == Variant::Onehot {
        push_condition(cfg, skill_id(task), &[], None, &mut cond);
        return Ok(cond);
    }
    let sentence = embed(text)?;
    let words = match (cfg.words, object_words(task)) {
        (true, Some([c, k])) => Some([embed(c)?, embed(k)?]),
        _ => None,
    };
    let words = words.as_ref().map(|[c, k]| [c.as_slice(), k.as_slice()]);
    push_condition(cfg, skill_id(task), &sentence, words, &mut cond);
    Ok(cond)
}

/// Appends the conditioning vector to `out` from its parts: the one-hot `skill` for
/// `onehot`; otherwise the `sentence`'s embedding and, with [`PolicyConfig::words`], the
/// object words' embeddings (zeros where there are none). Rollouts ([`condition`]) and
/// training batches (`train::Dataset::batch`) both lay it out here.
pub(crate) fn push_condition(
    cfg: &PolicyConfig,
    skill: usize,
    sentence: &[f32],
    words: Option<[&[f32]; 2]>,
    out: &mut Vec<f32>,
) {
    if cfg.variant == Variant::Onehot {
        out.extend((0..SKILL_IDS).map(|j| if j == skill { 1.0 } else { 0.0 }));
        return;
    }
    out.extend_from_slice(sentence);
    if cfg.words {
        match words {
            Some(w) => w.iter().for_each(|e| out.extend_from_slice(e)),
            None => out.resize(out.len() + 2 * sentence.len(), 0.0),
        }
    }
}
