//! The planner's scorer: the language model with its format's preamble run once, the
//! step prompt built, and the last steps remembered.

use super::{CandidateLp, Llm, LlmError, Primed};
use crate::prompt::Format;

/// The language model with its preamble run once and kept: what a planner holds for
/// its life.
pub struct StepScorer {
    llm: Llm,
    format: Format,
    base: Primed,
    /// The last few steps scored (prompt, candidates, scores), newest last: the closed
    /// loop asks again what the look-ahead asked before the first step, and the answer
    /// of the same model to the same tokens is the same.
    recent: std::collections::VecDeque<(String, Vec<String>, Vec<CandidateLp>)>,
}

/// How many scored steps a [`StepScorer`] remembers.
const RECENT: usize = 32;

impl StepScorer {
    /// Primes `llm` with `format`'s preamble.
    pub fn new(llm: Llm, format: Format) -> Result<StepScorer, LlmError> {
        StepScorer::with_preamble(llm, format, format.preamble())
    }

    /// Primes `llm` with another `preamble` (to compare prompts).
    pub fn with_preamble(
        mut llm: Llm,
        format: Format,
        preamble: &str,
    ) -> Result<StepScorer, LlmError> {
        let tokens = llm.tokenize_start(preamble)?;
        let base = llm.prime(&tokens)?;
        Ok(StepScorer {
            llm,
            format,
            base,
            recent: std::collections::VecDeque::new(),
        })
    }

    /// The model.
    pub fn llm(&self) -> &Llm {
        &self.llm
    }

    /// The prompt format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The log-likelihood of each candidate text as the next step of `instruction` on a
    /// table of `scene` after `history` (from memory when the same step was scored
    /// lately).
    pub fn step(
        &mut self,
        scene: &[String],
        instruction: &str,
        history: &[String],
        candidates: &[String],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let prefix = self.format.step_prompt(scene, instruction, history);
        if let Some((_, _, lps)) = self
            .recent
            .iter()
            .find(|(p, c, _)| *p == prefix && c.as_slice() == candidates)
        {
            return Ok(lps.clone());
        }
        let lps = self.score_uncached(&prefix, candidates)?;
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent
            .push_back((prefix, candidates.to_vec(), lps.clone()));
        Ok(lps)
    }

    fn score_uncached(
        &mut self,
        prefix: &str,
        candidates: &[String],
    ) -> Result<Vec<CandidateLp>, LlmError> {
        let conts: Vec<String> = candidates
            .iter()
            .map(|c| crate::prompt::continuation(c))
            .collect();
        self.llm.score_texts(&self.base, prefix, &conts)
    }
}
