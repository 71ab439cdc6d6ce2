//! Counting messages lost between a publisher and the recorder, by header sequence number.

use std::collections::BTreeMap;

/// Per-source sequence tracking for one channel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GapCounter {
    last: BTreeMap<String, u64>,
    gaps: u64,
}

impl GapCounter {
    /// Notes message `seq` from `source`. A jump forward counts the missing numbers; a
    /// jump back (the source restarted) starts over without counting.
    pub fn observe(&mut self, source: &str, seq: u64) {
        match self.last.get_mut(source) {
            Some(last) => {
                if seq > *last {
                    self.gaps += seq - *last - 1;
                }
                *last = seq;
            }
            None => {
                self.last.insert(source.to_string(), seq);
            }
        }
    }

    /// Messages missing so far.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_missing_numbers_per_source() {
        let mut g = GapCounter::default();
        for s in [0, 1, 2, 5, 6] {
            g.observe("a", s);
        }
        for s in [10, 11, 13] {
            g.observe("b", s);
        }
        g.observe("a", 0); // restart
        g.observe("a", 1);
        assert_eq!(g.gaps(), 3);
    }
}
