//! A plan corpus: generated instructions on generated tables, each with its gold plan,
//! for teaching the planner's language model (and measuring it on what it was not
//! taught). Pure and seeded: the same configuration gives the same corpus.
//!
//! Scenes use every colour the sim has. Instructions come from named constructions
//! ([`grammar::CONSTRUCTIONS`]), each one way of saying one kind of request, over our
//! own lexicon ([`lexicon`]) and the list of requests no skill can do ([`impossible`]),
//! then roughened the way people type ([`noise`]: both spellings, case, punctuation,
//! contractions, filler, a typo now and then). Gold plans come from the symbolic table
//! ([`solve`]); a request that cannot be done has "done" alone, and an ambiguous one
//! (the block, with two on the table) one of its readings, drawn.
//!
//! Two splits ([`Split`]): whole constructions are held out, and so is every fourth
//! entry of each shared list: a held-out corpus says things in ways and words training
//! never saw.
//!
//! No evaluation suite's sentence is generated: callers pass those sentences to
//! [`generate`], which skips them (compared after [`normalise`]).

pub mod grammar;
pub mod impossible;
pub mod lexicon;
pub mod noise;
/// The solver lives beside the corpus (`crate::solve`), which the suites use too.
pub use crate::solve;

use std::collections::BTreeSet;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::vocab::{COLORS, DONE};
use serde::Serialize;

use grammar::{Grammar, CONSTRUCTIONS};

/// Which half of the constructions and the lexicon a corpus draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// What training sees.
    Train,
    /// Constructions, words and requests training never sees.
    HeldOut,
}

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct CorpusConfig {
    /// Seed of scenes and sentences.
    pub seed: u64,
    /// How many examples.
    pub examples: usize,
    /// Which half of the lexicon.
    pub split: Split,
}

/// One instruction on one table, and its gold plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Example {
    /// The instruction.
    pub instruction: String,
    /// The table's objects.
    pub objects: Vec<String>,
    /// The gold plan: skill texts, "done" last (only "done" for a request that cannot
    /// be done).
    pub plan: Vec<String>,
    /// The predicates the instruction asks for (none for a request that cannot be
    /// done; for an ambiguous one, those of the reading drawn).
    pub success: Vec<String>,
    /// Its kind: one of [`CATEGORIES`].
    pub category: &'static str,
    /// The construction that said it ([`grammar::CONSTRUCTIONS`]).
    pub construction: &'static str,
}

/// The kinds of example.
pub const CATEGORIES: [&str; 8] = [
    "seen",
    "paraphrase",
    "category",
    "multi-step",
    "spatial",
    "stack",
    "infeasible",
    "ambiguous",
];

/// The order kinds are drawn in, round and round: requests that cannot be done three
/// times in thirteen (over a fifth: the shipped adapter of the eleventh session, at one
/// in seven, had lost the base model's refusals), descriptions, paraphrases and
/// sequences twice, the others once.
const DRAW_ORDER: [&str; 13] = [
    "seen",
    "paraphrase",
    "infeasible",
    "category",
    "multi-step",
    "infeasible",
    "spatial",
    "stack",
    "paraphrase",
    "infeasible",
    "category",
    "multi-step",
    "ambiguous",
];

impl Example {
    /// The example as an evaluation-suite line (DESIGN.md's JSON Lines format): `id`,
    /// `category`, `instruction`, `scene` (its objects, `seed`), `success`, `construction`,
    /// and `"expect": "refuse"` for a request that cannot be done, `"expect": "ask"` for
    /// an ambiguous one.
    pub fn suite_line(&self, id: &str, seed: u64) -> serde_json::Value {
        let mut v = serde_json::json!({
            "id": id,
            "category": self.category,
            "construction": self.construction,
            "instruction": self.instruction,
            "scene": {"objects": self.objects, "seed": seed},
            "success": self.success,
        });
        if self.plan.len() == 1 {
            v["expect"] = "refuse".into();
        } else if self.category == "ambiguous" {
            v["expect"] = "ask".into();
        }
        v
    }
}

/// A sentence as compared with an exclusion list: lower case, single spaces, no
/// surrounding punctuation.
pub fn normalise(sentence: &str) -> String {
    sentence
        .to_lowercase()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .trim_matches(|c: char| !c.is_alphanumeric())
        .to_string()
}

/// The instructions of the suite files `paths`, normalised: what [`generate`] is told
/// to exclude.
pub fn suite_sentences(paths: &[String]) -> Result<BTreeSet<String>, crate::suite::SuiteError> {
    let mut out = BTreeSet::new();
    for path in paths {
        for ep in crate::suite::load(path)? {
            out.insert(normalise(&ep.instruction));
        }
    }
    Ok(out)
}

/// `cfg.examples` examples, none of whose instructions is in `exclude` (normalised), no
/// two alike.
pub fn generate(cfg: &CorpusConfig, exclude: &BTreeSet<String>) -> Vec<Example> {
    let salt = match cfg.split {
        Split::Train => 0x7261_696e,
        Split::HeldOut => 0x6865_6c64,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ salt);
    let mut seen: BTreeSet<String> = BTreeSet::new();
    let mut out = Vec::with_capacity(cfg.examples);
    // Bounded: a small grammar may run out of new sentences.
    for _ in 0..cfg.examples.saturating_mul(50) {
        if out.len() == cfg.examples {
            break;
        }
        let category = DRAW_ORDER[out.len() % DRAW_ORDER.len()];
        let ways: Vec<&grammar::Construction> = CONSTRUCTIONS
            .iter()
            .filter(|c| c.category == category && c.in_split(cfg.split))
            .collect();
        let Some(&way) = ways.get(rng.gen_range(0..ways.len().max(1))) else {
            break;
        };
        let table = Table::draw(&mut rng);
        let mut g = Grammar {
            rng: &mut rng,
            split: cfg.split,
            table: &table,
        };
        let Some((text, goals)) = g.draw(way) else {
            continue;
        };
        let plan = match &goals {
            Some(goals) => match solve::solve(&table.objects, goals) {
                Some(p) => p,
                None => continue,
            },
            None => vec![DONE.to_string()],
        };
        let text = noise::roughen(&text, &mut rng, cfg.split);
        let key = normalise(&text);
        if exclude.contains(&key) || !seen.insert(key) {
            continue;
        }
        let success = goals.iter().flatten().map(|g| g.to_string()).collect();
        out.push(Example {
            instruction: text,
            objects: table.objects.clone(),
            plan,
            success,
            category,
            construction: way.name,
        });
    }
    out
}

/// A generated table: its blocks' and bowls' colours, and their names in scene order.
pub struct Table {
    /// The blocks' colours.
    pub blocks: Vec<&'static str>,
    /// The bowls' colours.
    pub bowls: Vec<&'static str>,
    /// Their names, blocks first.
    pub objects: Vec<String>,
}

impl Table {
    /// Two to four blocks and one to three bowls, each kind of distinct colours.
    fn draw(rng: &mut ChaCha8Rng) -> Table {
        let colours: Vec<&'static str> = COLORS.iter().map(|c| c.0).collect();
        let nb = rng.gen_range(2..=4);
        let nw = rng.gen_range(1..=3);
        let blocks: Vec<&str> = colours.choose_multiple(rng, nb).copied().collect();
        let bowls: Vec<&str> = colours.choose_multiple(rng, nw).copied().collect();
        let mut objects: Vec<String> = blocks.iter().map(|c| format!("{c} block")).collect();
        objects.extend(bowls.iter().map(|c| format!("{c} bowl")));
        Table {
            blocks,
            bowls,
            objects,
        }
    }

    /// A colour on no object of the table.
    fn absent(&self, rng: &mut ChaCha8Rng) -> Option<&'static str> {
        let free: Vec<&'static str> = COLORS
            .iter()
            .map(|c| c.0)
            .filter(|c| !self.blocks.contains(c) && !self.bowls.contains(c))
            .collect();
        free.choose(rng).copied()
    }
}

#[cfg(test)]
mod tests;
