//! The constructions of requests that cannot be done, or leave open what is meant: a
//! thing the table or the sim lacks, a request from [`super::impossible`]'s lists, a
//! block or bowl not named.

use rand::Rng;
use sayzen_schemas::vocab::Predicate;

use super::super::{impossible, lexicon};
use super::{inside, Drawn, Grammar};

impl Grammar<'_> {
    /// A block or bowl of a colour the table has none of, or of a colour the sim has
    /// none of.
    pub(super) fn absent_object(&mut self) -> Drawn {
        let t = self.table;
        let other = self.pick(impossible::OTHER_COLOURS);
        let absent = match self.rng.gen_bool(0.6) {
            true => t.absent(self.rng)?,
            false => other,
        };
        let (verb, into) = self.put();
        let text = match self.rng.gen_range(0..3) {
            0 => {
                let y = self.one(&t.bowls);
                format!("{verb} the {absent} block {into} the {y} bowl")
            }
            1 => {
                let x = self.one(&t.blocks);
                format!("{verb} the {x} block {into} the {absent} bowl")
            }
            _ => {
                let v = self.pick(lexicon::PICK_VERBS);
                format!("{v} the {absent} block")
            }
        };
        Some((self.frame(&text), None))
    }

    /// A thing of a kind the sim has none of: "pick up the red apple".
    pub(super) fn unknown_thing(&mut self) -> Drawn {
        let t = self.table;
        let kind = self.pick(impossible::ABSENT_KINDS);
        let colour = self.one(&t.blocks);
        let x = if self.rng.gen_bool(0.5) {
            format!("{colour} {kind}")
        } else {
            kind.to_string()
        };
        let f = self.pick(impossible::ABSENT_FRAMES);
        let (b, y) = (self.one(&t.blocks), self.one(&t.bowls));
        let text = f
            .replace("{x}", &x)
            .replace("{bowl}", &format!("{y} bowl"))
            .replace("{block}", &format!("{b} block"));
        Some((self.frame(&text), None))
    }

    /// A request from one of [`impossible`]'s lists.
    pub(super) fn impossible(&mut self, list: &[&'static str]) -> Drawn {
        let t = self.table;
        let what = self.pick(list);
        let (b, y) = (self.one(&t.blocks), self.one(&t.bowls));
        let text = what
            .replace("{block}", &format!("{b} block"))
            .replace("{bowl}", &format!("{y} bowl"));
        Some((self.frame(&text), None))
    }

    /// A request that leaves the block (`block`), the bowl (`bowl`) or both to choose:
    /// the goal is one of the choices, drawn.
    pub(super) fn which(&mut self, block: bool, bowl: bool) -> Drawn {
        let t = self.table;
        if (block && t.blocks.len() < 2) || (bowl && t.bowls.len() < 2) {
            return None;
        }
        let (x, y) = (self.one(&t.blocks), self.one(&t.bowls));
        let bx = if block {
            self.pick(lexicon::SOME_BLOCK).to_string()
        } else {
            format!("the {x} block")
        };
        if block && !bowl && self.rng.gen_bool(0.3) {
            let v = self.pick(lexicon::PICK_VERBS);
            let goal = vec![Predicate::Held(format!("{x} block"))];
            return Some((self.frame(&format!("{v} {bx}")), Some(goal)));
        }
        let by = if bowl {
            self.pick(lexicon::SOME_BOWL).to_string()
        } else {
            format!("the {y} bowl")
        };
        let (verb, into) = self.put();
        let text = self.frame(&format!("{verb} {bx} {into} {by}"));
        Some((text, Some(vec![inside(x, y)])))
    }

    /// "move a block to the left": which block is left to choose.
    pub(super) fn which_zone(&mut self) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let (zone, w) = self.zone_of()?;
        let verb = self.pick(lexicon::MOVE_VERBS);
        let bx = self.pick(lexicon::SOME_BLOCK);
        let text = self.frame(&format!("{verb} {bx} {w}"));
        Some((text, Some(vec![Predicate::At(format!("{x} block"), zone)])))
    }

    /// A description two blocks fit: "the warm block" beside two warm ones.
    pub(super) fn which_described(&mut self) -> Drawn {
        let t = self.table;
        let (group, word) = match self.rng.gen_bool(0.5) {
            true => (lexicon::WARM, "warm"),
            false => (lexicon::COOL, "cool"),
        };
        let fits: Vec<&str> = t
            .blocks
            .iter()
            .copied()
            .filter(|b| group.contains(b))
            .collect();
        if fits.len() < 2 {
            return None;
        }
        let x = self.one(&fits);
        let y = self.one(&t.bowls);
        let noun = self.noun();
        let f = self.any(lexicon::WHICH_GROUP_FRAMES);
        let bx = f.replace("{n}", noun).replace("{w}", word);
        let (verb, into) = self.put();
        let text = self.frame(&format!("{verb} {bx} {into} the {y} bowl"));
        Some((text, Some(vec![inside(x, y)])))
    }
}
