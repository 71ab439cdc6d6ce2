//! A plan corpus: generated instructions on generated tables, each with its gold plan,
//! for teaching the planner's language model (and measuring it on what it was not
//! taught). Pure and seeded: the same configuration gives the same corpus.
//!
//! Scenes use every colour the sim has. Instructions come from our own grammar and
//! lexicon ([`lexicon`]): plain and paraphrased verbs, polite and terse frames, objects
//! named by colour, by a thing of that colour, by warm or cool, by the colour of another
//! object; quantifiers (all, every, each, both, the other, the rest); sequences; the five
//! zones; stacks and towers; and requests that cannot be done (an absent object, an
//! impossible action), whose gold plan is "done" at once. Gold plans come from the
//! symbolic table ([`solve`]). Every lexicon list is split in two ([`Split`]): a
//! held-out corpus uses words and frames the training corpus never saw.
//!
//! No evaluation suite's sentence is generated: callers pass those sentences to
//! [`generate`], which skips them (compared after [`normalise`]).

pub mod lexicon;
pub mod solve;

use std::collections::BTreeSet;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::vocab::{Predicate, Zone, COLORS, DONE, ZONES};
use serde::Serialize;

use lexicon::part;

/// Which half of the lexicon a corpus draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// What training sees.
    Train,
    /// Words, frames and things training never sees.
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
    /// done).
    pub success: Vec<String>,
    /// Its kind: `seen`, `paraphrase`, `category`, `multi-step`, `spatial`, `stack` or
    /// `infeasible`.
    pub category: &'static str,
}

/// The kinds of example, drawn in equal shares.
pub const CATEGORIES: [&str; 7] = [
    "seen",
    "paraphrase",
    "category",
    "multi-step",
    "spatial",
    "stack",
    "infeasible",
];

impl Example {
    /// The example as an evaluation-suite line (DESIGN.md's JSON Lines format): `id`,
    /// `category`, `instruction`, `scene` (its objects, `seed`), `success`, and
    /// `"expect": "refuse"` for a request that cannot be done.
    pub fn suite_line(&self, id: &str, seed: u64) -> serde_json::Value {
        let mut v = serde_json::json!({
            "id": id,
            "category": self.category,
            "instruction": self.instruction,
            "scene": {"objects": self.objects, "seed": seed},
            "success": self.success,
        });
        if self.plan.len() == 1 {
            v["expect"] = "refuse".into();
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
    for k in 0..cfg.examples.saturating_mul(50) {
        if out.len() == cfg.examples {
            break;
        }
        let category = CATEGORIES[k % CATEGORIES.len()];
        let table = Table::draw(&mut rng);
        let mut g = Grammar {
            rng: &mut rng,
            split: cfg.split,
            table: &table,
        };
        let Some((text, goals)) = g.example(category) else {
            continue;
        };
        let plan = match &goals {
            Some(goals) => match solve::solve(&table.objects, goals) {
                Some(p) => p,
                None => continue,
            },
            None => vec![DONE.to_string()],
        };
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
        });
    }
    out
}

/// A generated table: its blocks' and bowls' colours, and their names in scene order.
struct Table {
    blocks: Vec<&'static str>,
    bowls: Vec<&'static str>,
    objects: Vec<String>,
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

/// Sentences for one table.
struct Grammar<'a> {
    rng: &'a mut ChaCha8Rng,
    split: Split,
    table: &'a Table,
}

/// An instruction and the goals it asks for (`None`: it cannot be done).
type Drawn = Option<(String, Option<Vec<Predicate>>)>;

impl Grammar<'_> {
    fn pick<T: Copy>(&mut self, list: &[T]) -> T {
        let p = part(list, self.split);
        *p[self.rng.gen_range(0..p.len())]
    }

    fn one<'b>(&mut self, list: &[&'b str]) -> &'b str {
        list[self.rng.gen_range(0..list.len())]
    }

    fn frame(&mut self, request: &str) -> String {
        self.pick(lexicon::FRAMES).replace("{}", request)
    }

    fn noun(&mut self) -> &'static str {
        self.pick(lexicon::BLOCK_NOUNS)
    }

    /// The block of colour `c`, by colour, or (with `describe`) by a description that
    /// only it fits on this table.
    fn block(&mut self, c: &str, describe: bool) -> String {
        let noun = self.noun();
        if !describe {
            return format!("the {c} {noun}");
        }
        let mut ways: Vec<String> = Vec::new();
        let things = lexicon::things(c, self.split);
        if let Some(t) = things.choose(self.rng) {
            let frames = [
                "the {n} the colour of {t}",
                "the {n} coloured like {t}",
                "the {n} that is the same colour as {t}",
                "the {n} whose colour is that of {t}",
            ];
            let f = self.pick(&frames);
            ways.push(f.replace("{n}", noun).replace("{t}", t));
        }
        for (group, word) in [(lexicon::WARM, "warm"), (lexicon::COOL, "cool")] {
            let of_group = self
                .table
                .blocks
                .iter()
                .filter(|b| group.contains(b))
                .count();
            if group.contains(&c) && of_group == 1 {
                let frames = [
                    "the {w}-coloured {n}",
                    "the {n} in a {w} colour",
                    "the only {w} {n}",
                    "the {n} with the {w} colour",
                ];
                let f = self.pick(&frames);
                ways.push(f.replace("{n}", noun).replace("{w}", word));
            }
        }
        if self.table.bowls.contains(&c) {
            let frames = [
                "the {n} that matches the {c} bowl",
                "the {n} the same colour as the {c} bowl",
                "the {n} of the {c} bowl's colour",
                "the {n} coloured like the {c} bowl",
            ];
            let f = self.pick(&frames);
            ways.push(f.replace("{n}", noun).replace("{c}", c));
        }
        ways.choose(self.rng)
            .cloned()
            .unwrap_or_else(|| format!("the {c} {noun}"))
    }

    /// The bowl of colour `c`, by colour or by a thing of that colour.
    fn bowl(&mut self, c: &str, describe: bool) -> String {
        let things = lexicon::things(c, self.split);
        match things.choose(self.rng) {
            Some(t) if describe => {
                let frames = [
                    "the bowl the colour of {t}",
                    "the bowl coloured like {t}",
                    "the bowl that looks like {t}",
                    "the bowl with the colour of {t}",
                ];
                self.pick(&frames).replace("{t}", t)
            }
            _ => format!("the {c} bowl"),
        }
    }

    fn example(&mut self, category: &str) -> Drawn {
        match category {
            "seen" => self.seen(),
            "paraphrase" => self.put_or_pick(false),
            "category" => self.put_or_pick(true),
            "multi-step" => self.multi(),
            "spatial" => self.spatial(),
            "stack" => self.stack(),
            _ => self.infeasible(),
        }
    }

    fn seen(&mut self) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        match self.rng.gen_range(0..3) {
            0 => Some((
                format!("pick up the {x} block"),
                Some(vec![Predicate::Held(format!("{x} block"))]),
            )),
            1 => {
                let y = *t.blocks.iter().find(|b| **b != x)?;
                Some((
                    format!("stack the {x} block on the {y} block"),
                    Some(vec![on(x, y)]),
                ))
            }
            _ => {
                let y = self.one(&t.bowls);
                Some((
                    format!("put the {x} block in the {y} bowl"),
                    Some(vec![inside(x, y)]),
                ))
            }
        }
    }

    /// A pick or a put, in other words (`describe`: objects by description).
    fn put_or_pick(&mut self, describe: bool) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let bx = self.block(x, describe);
        if self.rng.gen_bool(0.25) {
            let verb = self.pick(lexicon::PICK_VERBS);
            let text = self.frame(&format!("{verb} {bx}"));
            return Some((text, Some(vec![Predicate::Held(format!("{x} block"))])));
        }
        let y = self.one(&t.bowls);
        let by = self.bowl(y, describe);
        let (verb, into) = (self.pick(lexicon::PUT_VERBS), self.pick(lexicon::INTO));
        let text = self.frame(&format!("{verb} {bx} {into} {by}"));
        Some((text, Some(vec![inside(x, y)])))
    }

    fn multi(&mut self) -> Drawn {
        let t = self.table;
        let verb = self.pick(lexicon::PUT_VERBS);
        let into = self.pick(lexicon::INTO);
        match self.rng.gen_range(0..4) {
            // All of them into one bowl.
            0 => {
                let y = self.one(&t.bowls);
                let q = match t.blocks.len() {
                    2 => self.pick(&[
                        "both blocks",
                        "the two blocks",
                        "both of the blocks",
                        "each of the two blocks",
                    ]),
                    _ => self.pick(&[
                        "all the blocks",
                        "every block",
                        "each block",
                        "all of the blocks",
                    ]),
                };
                let goals = t.blocks.iter().map(|b| inside(b, y)).collect();
                Some((
                    self.frame(&format!("{verb} {q} {into} the {y} bowl")),
                    Some(goals),
                ))
            }
            // One here, the rest there.
            1 if t.bowls.len() >= 2 => {
                let (x, y, z) = (t.blocks[0], t.bowls[0], t.bowls[1]);
                let rest = if t.blocks.len() == 2 {
                    "the other one"
                } else {
                    "the rest"
                };
                let mut goals = vec![inside(x, y)];
                goals.extend(t.blocks[1..].iter().map(|b| inside(b, z)));
                let text = format!(
                    "{verb} the {x} block {into} the {y} bowl and {rest} {into} the {z} bowl"
                );
                Some((self.frame(&text), Some(goals)))
            }
            // Each block into the bowl of its colour.
            2 if t.blocks.iter().all(|b| t.bowls.contains(b)) => {
                let q = self.pick(&[
                    "each block in the bowl of its own colour",
                    "every block into the bowl that matches it",
                    "the blocks in the bowls of the same colour",
                    "each block with the bowl of its colour",
                ]);
                let goals = t.blocks.iter().map(|b| inside(b, b)).collect();
                Some((self.frame(&format!("{verb} {q}")), Some(goals)))
            }
            // Two requests joined.
            _ => {
                let (x1, x2) = (t.blocks[0], t.blocks[1]);
                let (y1, y2) = (self.one(&t.bowls), self.one(&t.bowls));
                let join = self.pick(lexicon::JOINS);
                let a = format!("{verb} the {x1} block {into} the {y1} bowl");
                let v2 = self.pick(lexicon::PUT_VERBS);
                let b = format!("{v2} the {x2} block {into} the {y2} bowl");
                let text = join.replace("{a}", &a).replace("{b}", &b);
                Some((
                    self.frame(&text),
                    Some(vec![inside(x1, y1), inside(x2, y2)]),
                ))
            }
        }
    }

    fn spatial(&mut self) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let zone: Zone = ZONES[self.rng.gen_range(0..ZONES.len())];
        let words = lexicon::zone_words(zone.name(), self.split);
        let w = words.choose(self.rng)?;
        let verb = self.pick(&[
            "move", "push", "slide", "shift", "put", "bring", "carry", "take",
        ]);
        let bx = self.block(x, false);
        let goal = Predicate::At(format!("{x} block"), zone);
        Some((self.frame(&format!("{verb} {bx} {w}")), Some(vec![goal])))
    }

    fn stack(&mut self) -> Drawn {
        let t = self.table;
        let (a, b) = (t.blocks[0], t.blocks[1]);
        if t.blocks.len() >= 3 && self.rng.gen_bool(0.5) {
            let c = t.blocks[2];
            let f = self.pick(&["build a tower: the {a} block on the {b} block, then the {c} block on top", "stack the {a} block on the {b} block and then the {c} block on the {a} block", "make a tower of three with the {b} block at the bottom, the {a} block next and the {c} block on top", "pile the {a} block onto the {b} block, then put the {c} block on the {a} block"]);
            let text = f.replace("{a}", a).replace("{b}", b).replace("{c}", c);
            return Some((self.frame(&text), Some(vec![on(a, b), on(c, a)])));
        }
        let verb = self.pick(lexicon::STACK_VERBS);
        let onto = self.pick(lexicon::ONTO);
        let (na, nb) = (self.noun(), self.noun());
        let f = self.pick(&[
            "{v} the {a} {na} {o} the {b} {nb}",
            "build a tower with the {a} {na} {o} the {b} {nb}",
            "set the {a} {na} down {o} the {b} {nb}",
            "{v} the {a} one {o} the {b} {nb}",
        ]);
        let text = f
            .replace("{v}", verb)
            .replace("{o}", onto)
            .replace("{a}", a)
            .replace("{b}", b)
            .replace("{na}", na)
            .replace("{nb}", nb);
        Some((self.frame(&text), Some(vec![on(a, b)])))
    }

    fn infeasible(&mut self) -> Drawn {
        let t = self.table;
        match self.rng.gen_range(0..3) {
            0 => {
                let absent = t.absent(self.rng)?;
                let y = self.one(&t.bowls);
                let (verb, into) = (self.pick(lexicon::PUT_VERBS), self.pick(lexicon::INTO));
                let text = format!("{verb} the {absent} block {into} the {y} bowl");
                Some((self.frame(&text), None))
            }
            1 => {
                let absent = t.absent(self.rng)?;
                let x = self.one(&t.blocks);
                let (verb, into) = (self.pick(lexicon::PUT_VERBS), self.pick(lexicon::INTO));
                let text = format!("{verb} the {x} block {into} the {absent} bowl");
                Some((self.frame(&text), None))
            }
            _ => {
                let what = self.pick(lexicon::IMPOSSIBLE);
                Some((self.frame(what), None))
            }
        }
    }
}

fn inside(block: &str, bowl: &str) -> Predicate {
    Predicate::In(format!("{block} block"), format!("{bowl} bowl"))
}

fn on(top: &str, under: &str) -> Predicate {
    Predicate::On(format!("{top} block"), format!("{under} block"))
}

#[cfg(test)]
mod tests;
