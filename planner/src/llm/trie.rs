//! The candidates' tokens as a prefix tree, and each candidate's scores read off the
//! next-token distributions at its nodes.

use std::collections::BTreeMap;

use super::{CandidateLp, LlmError, Tokens};

/// The candidates' tokens as a prefix tree: node 0 is the prefix.
pub(super) struct Trie {
    pub(super) children: Vec<BTreeMap<u32, usize>>,
    pub(super) parent: Vec<usize>,
    pub(super) token: Vec<u32>,
    pub(super) ends: Vec<usize>,
}

impl Trie {
    pub(super) fn new(candidates: &[Tokens]) -> Result<Trie, LlmError> {
        let mut t = Trie {
            children: vec![BTreeMap::new()],
            parent: vec![0],
            token: vec![0],
            ends: Vec::with_capacity(candidates.len()),
        };
        for c in candidates {
            if c.is_empty() {
                return Err(LlmError::Empty("an empty candidate"));
            }
            let mut node = 0;
            for &tok in c {
                let next = t.children.len();
                let child = *t.children[node].entry(tok).or_insert(next);
                if child == next {
                    t.children.push(BTreeMap::new());
                    t.parent.push(node);
                    t.token.push(tok);
                }
                node = child;
            }
            t.ends.push(node);
        }
        Ok(t)
    }

    /// Each candidate's scores, given the next-token distribution after each node that
    /// has children.
    pub(super) fn walk<'a>(
        &self,
        candidates: &[Tokens],
        dist: impl Fn(usize) -> &'a [f32],
    ) -> Vec<CandidateLp> {
        let n = self.children.len();
        let (mut logprob, mut gap, mut constrained) = (vec![0f64; n], vec![0f64; n], vec![0f64; n]);
        // Per parent: the model's best token, and the log of the mass of the tokens the
        // candidates continue with.
        let mut top = vec![f32::NEG_INFINITY; n];
        let mut mass = vec![f64::NEG_INFINITY; n];
        let lp_of = |d: &[f32], t: u32| d.get(t as usize).copied().unwrap_or(f32::NEG_INFINITY);
        for p in 0..n {
            if self.children[p].is_empty() {
                continue;
            }
            let d = dist(p);
            top[p] = d.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let lps: Vec<f64> = self.children[p]
                .keys()
                .map(|&t| lp_of(d, t) as f64)
                .collect();
            let m = lps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            mass[p] = m + lps.iter().map(|l| (l - m).exp()).sum::<f64>().ln();
        }
        // Node ids are in creation order: a parent is always scored before its child.
        for k in 1..n {
            let p = self.parent[k];
            let lp = lp_of(dist(p), self.token[k]);
            logprob[k] = logprob[p] + lp as f64;
            gap[k] = gap[p].max((top[p] - lp) as f64);
            constrained[k] = constrained[p] + lp as f64 - mass[p];
        }
        self.ends
            .iter()
            .zip(candidates)
            .map(|(&n, c)| CandidateLp {
                logprob: logprob[n],
                tokens: c.len(),
                worst_gap: gap[n],
                constrained: constrained[n],
            })
            .collect()
    }
}
