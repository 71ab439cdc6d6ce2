//! The corpus's constructions: each is one way of saying one kind of request, with a
//! name, a category and the split it belongs to ([`Share`]). Whole constructions are
//! held out, not only words: a held-out corpus says things in ways training never
//! heard (adjectives of colour, comparisons, plural coordination, sequences told
//! backwards, towers from the top down, fronted places, objects put "under" another,
//! descriptions that leave several blocks to choose from).

use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::vocab::{Predicate, Zone, ZONES};

use super::lexicon::{self, part};
use super::{impossible, Split, Table};

mod unclear;

/// An instruction and the goals it asks for (`None` inside: it cannot be done).
pub type Drawn = Option<(String, Option<Vec<Predicate>>)>;

/// Which corpus may use a construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Share {
    /// Both (the skills' own plain wording).
    Both,
    /// Training alone.
    Train,
    /// The held-out corpus alone.
    HeldOut,
}

/// One way of saying one kind of request.
pub struct Construction {
    /// Its name, as examples and reports carry it.
    pub name: &'static str,
    /// The category of the requests it makes.
    pub category: &'static str,
    /// Which corpus uses it.
    pub share: Share,
    make: fn(&mut Grammar) -> Drawn,
}

impl Construction {
    /// Whether `split` may use it.
    pub fn in_split(&self, split: Split) -> bool {
        matches!(
            (self.share, split),
            (Share::Both, _) | (Share::Train, Split::Train) | (Share::HeldOut, Split::HeldOut)
        )
    }
}

macro_rules! c {
    ($name:literal, $cat:literal, $share:ident, $f:expr) => {
        Construction {
            name: $name,
            category: $cat,
            share: Share::$share,
            make: $f,
        }
    };
}

/// Every construction.
pub const CONSTRUCTIONS: &[Construction] = &[
    c!("plain-pick", "seen", Both, |g| g.plain(0)),
    c!("plain-put", "seen", Both, |g| g.plain(1)),
    c!("plain-stack", "seen", Both, |g| g.plain(2)),
    c!("verb-frame-put", "paraphrase", Train, |g| g
        .put_or_pick(false, 0)),
    c!("verb-frame-pick", "paraphrase", Train, |g| g
        .put_or_pick(false, 1)),
    c!("goal-state", "paraphrase", Train, |g| g.goal_state()),
    c!("held-out-words", "paraphrase", HeldOut, |g| g
        .put_or_pick(false, 2)),
    c!("fronted-place", "paraphrase", HeldOut, |g| g.fronted()),
    c!("description", "category", Train, |g| {
        g.put_or_pick(true, 2)
    }),
    c!("negation", "category", Train, |g| g.contrast(false)),
    c!("adjective-description", "category", HeldOut, |g| g
        .adjective()),
    c!("comparison", "category", HeldOut, |g| g.contrast(true)),
    c!("all-into-one", "multi-step", Train, |g| g.all_into_one()),
    c!("one-then-the-rest", "multi-step", Train, |g| g.the_rest()),
    c!("each-to-its-colour", "multi-step", Train, |g| g
        .own_colour()),
    c!("joined-in-order", "multi-step", Train, |g| g.joined(false)),
    c!("coordinated-objects", "multi-step", Train, |g| g
        .coordinated(false)),
    c!("all-but-one", "multi-step", Train, |g| g.all_but()),
    c!("plural-coordination", "multi-step", HeldOut, |g| g
        .coordinated(true)),
    c!("joined-backwards", "multi-step", HeldOut, |g| g
        .joined(true)),
    c!("zone-phrase", "spatial", Train, |g| g.zone(false)),
    c!("zone-goes", "spatial", Train, |g| g.zone_goes()),
    c!("zone-fronted", "spatial", HeldOut, |g| g.zone(true)),
    c!("stack-two", "stack", Train, |g| g.stack_two()),
    c!("tower-steps", "stack", Train, |g| g.tower(0)),
    c!("tower-bottom-up", "stack", Train, |g| g.tower(1)),
    c!("tower-top-down", "stack", HeldOut, |g| g.tower(2)),
    c!("under", "stack", HeldOut, |g| g.under()),
    c!("absent-colour-object", "infeasible", Both, |g| g
        .absent_object()),
    c!("unknown-thing", "infeasible", Both, |g| g.unknown_thing()),
    c!("chore", "infeasible", Both, |g| g
        .impossible(impossible::CHORES)),
    c!("speech", "infeasible", Both, |g| g
        .impossible(impossible::SPEECH)),
    c!("table-action", "infeasible", Both, |g| g
        .impossible(impossible::TABLE)),
    c!("object-action", "infeasible", Both, |g| {
        g.impossible(impossible::OBJECT_ACTIONS)
    }),
    c!("which-block", "ambiguous", Train, |g| g.which(true, false)),
    c!("which-bowl", "ambiguous", Train, |g| g.which(false, true)),
    c!("which-block-and-bowl", "ambiguous", Train, |g| g
        .which(true, true)),
    c!("which-zone-block", "ambiguous", HeldOut, |g| g.which_zone()),
    c!("which-described", "ambiguous", HeldOut, |g| g
        .which_described()),
];

/// Sentences for one table.
pub struct Grammar<'a> {
    pub rng: &'a mut ChaCha8Rng,
    pub split: Split,
    pub table: &'a Table,
}

fn inside(block: &str, bowl: &str) -> Predicate {
    Predicate::In(format!("{block} block"), format!("{bowl} bowl"))
}

fn on(top: &str, under: &str) -> Predicate {
    Predicate::On(format!("{top} block"), format!("{under} block"))
}

/// A thing's name without its article ("a ripe cherry" → "ripe cherry").
fn bare(thing: &str) -> &str {
    thing
        .strip_prefix("a ")
        .or_else(|| thing.strip_prefix("an "))
        .or_else(|| thing.strip_prefix("the "))
        .unwrap_or(thing)
}

impl Grammar<'_> {
    /// A construction's sentence for this table.
    pub fn draw(&mut self, c: &Construction) -> Drawn {
        (c.make)(self)
    }

    fn pick<T: Copy>(&mut self, list: &[T]) -> T {
        let p = part(list, self.split);
        *p[self.rng.gen_range(0..p.len())]
    }

    /// One entry of a construction's own list (the construction is split, not its list).
    fn any<T: Copy>(&mut self, list: &[T]) -> T {
        list[self.rng.gen_range(0..list.len())]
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

    fn put(&mut self) -> (&'static str, &'static str) {
        (self.pick(lexicon::PUT_VERBS), self.pick(lexicon::INTO))
    }

    /// The block of colour `c` by a description that only it fits here, else by colour.
    fn block(&mut self, c: &str, describe: bool) -> String {
        let noun = self.noun();
        if !describe {
            return format!("the {c} {noun}");
        }
        let mut ways: Vec<String> = Vec::new();
        if let Some(t) = lexicon::things(c, self.split).choose(self.rng) {
            let f = self.any(lexicon::THING_FRAMES);
            ways.push(f.replace("{n}", noun).replace("{t}", t));
        }
        for (group, word) in [(lexicon::WARM, "warm"), (lexicon::COOL, "cool")] {
            let of_group = self.table.blocks.iter().filter(|b| group.contains(b));
            if group.contains(&c) && of_group.count() == 1 {
                let f = self.any(lexicon::GROUP_FRAMES);
                ways.push(f.replace("{n}", noun).replace("{w}", word));
            }
        }
        if self.table.bowls.contains(&c) {
            let f = self.any(lexicon::MATCH_FRAMES);
            ways.push(f.replace("{n}", noun).replace("{c}", c));
        }
        ways.choose(self.rng)
            .cloned()
            .unwrap_or_else(|| format!("the {c} {noun}"))
    }

    /// The bowl of colour `c`, by colour or by a thing of that colour.
    fn bowl(&mut self, c: &str, describe: bool) -> String {
        match lexicon::things(c, self.split).choose(self.rng) {
            Some(t) if describe => self.any(lexicon::BOWL_FRAMES).replace("{t}", t),
            _ => format!("the {c} bowl"),
        }
    }

    /// The skills' own wording: 0 pick, 1 put, 2 stack.
    fn plain(&mut self, which: u8) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        match which {
            0 => Some((
                format!("pick up the {x} block"),
                Some(vec![Predicate::Held(format!("{x} block"))]),
            )),
            1 => {
                let y = self.one(&t.bowls);
                let goal = vec![inside(x, y)];
                Some((format!("put the {x} block in the {y} bowl"), Some(goal)))
            }
            _ => {
                let y = *t.blocks.iter().find(|b| **b != x)?;
                let goal = vec![on(x, y)];
                Some((format!("stack the {x} block on the {y} block"), Some(goal)))
            }
        }
    }

    /// A pick or a put in a frame with other verbs: 0 put, 1 pick, 2 either;
    /// `describe`: the objects by description.
    fn put_or_pick(&mut self, describe: bool, which: u8) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let bx = self.block(x, describe);
        if which == 1 || (which == 2 && self.rng.gen_bool(0.25)) {
            let verb = self.pick(lexicon::PICK_VERBS);
            let text = self.frame(&format!("{verb} {bx}"));
            return Some((text, Some(vec![Predicate::Held(format!("{x} block"))])));
        }
        let y = self.one(&t.bowls);
        let by = self.bowl(y, describe);
        let (verb, into) = self.put();
        let text = self.frame(&format!("{verb} {bx} {into} {by}"));
        Some((text, Some(vec![inside(x, y)])))
    }

    /// The place asked for as a state: "i want the red block in the green bowl".
    fn goal_state(&mut self) -> Drawn {
        let t = self.table;
        let (x, y) = (self.one(&t.blocks), self.one(&t.bowls));
        let bx = self.block(x, false);
        let into = self.pick(lexicon::INTO);
        let f = self.any(lexicon::GOAL_STATE_FRAMES);
        let text = f
            .replace("{x}", &bx)
            .replace("{in}", into)
            .replace("{y}", &format!("the {y} bowl"));
        Some((text, Some(vec![inside(x, y)])))
    }

    /// The place first: "into the green bowl, put the red block".
    fn fronted(&mut self) -> Drawn {
        let t = self.table;
        let (x, y) = (self.one(&t.blocks), self.one(&t.bowls));
        let bx = self.block(x, false);
        let (verb, into) = self.put();
        let f = self.any(lexicon::FRONTED_FRAMES);
        let text = f
            .replace("{v}", verb)
            .replace("{x}", &bx)
            .replace("{in}", into)
            .replace("{y}", &format!("the {y} bowl"));
        Some((text, Some(vec![inside(x, y)])))
    }

    /// The block by an adjective of colour: "the lemon-coloured cube".
    fn adjective(&mut self) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let thing = *lexicon::things(x, self.split).choose(self.rng)?;
        let noun = self.noun();
        let f = self.any(lexicon::ADJECTIVE_FRAMES);
        let bx = f.replace("{t}", bare(thing)).replace("{n}", noun);
        let y = self.one(&t.bowls);
        let (verb, into) = self.put();
        let text = self.frame(&format!("{verb} {bx} {into} the {y} bowl"));
        Some((text, Some(vec![inside(x, y)])))
    }

    /// Of two blocks, the one that is not of a colour (`comparison` false) or the warmer
    /// or cooler one (true).
    fn contrast(&mut self, comparison: bool) -> Drawn {
        let t = self.table;
        if t.blocks.len() != 2 {
            return None;
        }
        let (a, b) = (t.blocks[0], t.blocks[1]);
        let noun = self.noun();
        let (x, desc) = if comparison {
            let warm = |c: &str| lexicon::WARM.contains(&c);
            if warm(a) == warm(b) {
                return None;
            }
            let (w, c) = if warm(a) { (a, b) } else { (b, a) };
            let f = self.any(lexicon::COMPARISON_FRAMES);
            let (x, word) = if self.rng.gen_bool(0.5) {
                (w, "warmer")
            } else {
                (c, "cooler")
            };
            (x, f.replace("{w}", word).replace("{n}", noun))
        } else {
            let (x, not) = if self.rng.gen_bool(0.5) {
                (a, b)
            } else {
                (b, a)
            };
            let f = self.any(lexicon::NEGATION_FRAMES);
            (x, f.replace("{c}", not).replace("{n}", noun))
        };
        let y = self.one(&t.bowls);
        let (verb, into) = self.put();
        let text = self.frame(&format!("{verb} {desc} {into} the {y} bowl"));
        Some((text, Some(vec![inside(x, y)])))
    }

    fn all_into_one(&mut self) -> Drawn {
        let t = self.table;
        let y = self.one(&t.bowls);
        let q = match t.blocks.len() {
            2 => self.any(lexicon::BOTH),
            _ => self.any(lexicon::ALL),
        };
        let (verb, into) = self.put();
        let goals = t.blocks.iter().map(|b| inside(b, y)).collect();
        let text = self.frame(&format!("{verb} {q} {into} the {y} bowl"));
        Some((text, Some(goals)))
    }

    fn the_rest(&mut self) -> Drawn {
        let t = self.table;
        if t.bowls.len() < 2 {
            return None;
        }
        let (x, y, z) = (t.blocks[0], t.bowls[0], t.bowls[1]);
        let rest = if t.blocks.len() == 2 {
            "the other one"
        } else {
            "the rest"
        };
        let mut goals = vec![inside(x, y)];
        goals.extend(t.blocks[1..].iter().map(|b| inside(b, z)));
        let (verb, into) = self.put();
        let text =
            format!("{verb} the {x} block {into} the {y} bowl and {rest} {into} the {z} bowl");
        Some((self.frame(&text), Some(goals)))
    }

    fn own_colour(&mut self) -> Drawn {
        let t = self.table;
        if !t.blocks.iter().all(|b| t.bowls.contains(b)) {
            return None;
        }
        let q = self.any(lexicon::OWN_COLOUR);
        let goals = t.blocks.iter().map(|b| inside(b, b)).collect();
        Some((self.frame(q), Some(goals)))
    }

    /// Two requests joined, told in order (`backwards` false) or the later one first.
    fn joined(&mut self, backwards: bool) -> Drawn {
        let t = self.table;
        let (x1, x2) = (t.blocks[0], t.blocks[1]);
        let (y1, y2) = (self.one(&t.bowls), self.one(&t.bowls));
        let (v1, into) = self.put();
        let v2 = self.pick(lexicon::PUT_VERBS);
        let a = format!("{v1} the {x1} block {into} the {y1} bowl");
        let b = format!("{v2} the {x2} block {into} the {y2} bowl");
        let join = if backwards {
            self.any(lexicon::JOINS_BACKWARDS)
        } else {
            self.any(lexicon::JOINS)
        };
        let text = join.replace("{a}", &a).replace("{b}", &b);
        let goals = vec![inside(x1, y1), inside(x2, y2)];
        // "before you …, …" reads as a sentence of its own, not inside a frame.
        let text = match text.starts_with("before") {
            true => text,
            false => self.frame(&text),
        };
        Some((text, Some(goals)))
    }

    /// Two named blocks into one bowl: "the red block and the blue block" or, `plural`,
    /// "the red and blue blocks".
    fn coordinated(&mut self, plural: bool) -> Drawn {
        let t = self.table;
        if t.blocks.len() < 3 && !plural && self.rng.gen_bool(0.5) {
            return None;
        }
        let mut two: Vec<&str> = t.blocks.choose_multiple(self.rng, 2).copied().collect();
        two.sort_by_key(|c| t.blocks.iter().position(|b| b == c));
        let y = self.one(&t.bowls);
        let f = if plural {
            self.any(lexicon::PLURAL_PAIRS)
        } else {
            self.any(lexicon::PAIRS)
        };
        let pair = f.replace("{a}", two[0]).replace("{b}", two[1]);
        let (verb, into) = self.put();
        let goals = two.iter().map(|b| inside(b, y)).collect();
        let text = self.frame(&format!("{verb} {pair} {into} the {y} bowl"));
        Some((text, Some(goals)))
    }

    /// Every block but one into a bowl.
    fn all_but(&mut self) -> Drawn {
        let t = self.table;
        if t.blocks.len() < 3 {
            return None;
        }
        let x = self.one(&t.blocks);
        let y = self.one(&t.bowls);
        let f = self.any(lexicon::ALL_BUT);
        let (verb, into) = self.put();
        let goals = t
            .blocks
            .iter()
            .filter(|b| **b != x)
            .map(|b| inside(b, y))
            .collect();
        let q = f.replace("{x}", x);
        Some((
            self.frame(&format!("{verb} {q} {into} the {y} bowl")),
            Some(goals),
        ))
    }

    fn zone_of(&mut self) -> Option<(Zone, &'static str)> {
        let zone: Zone = ZONES[self.rng.gen_range(0..ZONES.len())];
        let words = lexicon::zone_words(zone.name(), self.split);
        Some((zone, *words.choose(self.rng)?))
    }

    /// "move the red block to the left side", or `fronted`: "over to the left with the
    /// red block".
    fn zone(&mut self, fronted: bool) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let (zone, w) = self.zone_of()?;
        let verb = self.pick(lexicon::MOVE_VERBS);
        let bx = self.block(x, false);
        let text = if fronted {
            let f = self.any(lexicon::ZONE_FRONTED);
            f.replace("{w}", w).replace("{v}", verb).replace("{x}", &bx)
        } else {
            self.frame(&format!("{verb} {bx} {w}"))
        };
        Some((text, Some(vec![Predicate::At(format!("{x} block"), zone)])))
    }

    /// "the red block goes to the left side".
    fn zone_goes(&mut self) -> Drawn {
        let t = self.table;
        let x = self.one(&t.blocks);
        let (zone, w) = self.zone_of()?;
        let bx = self.block(x, false);
        let f = self.any(lexicon::ZONE_GOES);
        let text = f.replace("{x}", &bx).replace("{w}", w);
        Some((text, Some(vec![Predicate::At(format!("{x} block"), zone)])))
    }

    fn stack_two(&mut self) -> Drawn {
        let t = self.table;
        let (a, b) = (t.blocks[0], t.blocks[1]);
        let verb = self.pick(lexicon::STACK_VERBS);
        let onto = self.pick(lexicon::ONTO);
        let (na, nb) = (self.noun(), self.noun());
        let f = self.any(lexicon::STACK_FRAMES);
        let text = f
            .replace("{v}", verb)
            .replace("{o}", onto)
            .replace("{a}", a)
            .replace("{b}", b)
            .replace("{na}", na)
            .replace("{nb}", nb);
        Some((self.frame(&text), Some(vec![on(a, b)])))
    }

    /// A tower of three: 0 told as steps, 1 listed from the bottom up, 2 from the top
    /// down.
    fn tower(&mut self, how: u8) -> Drawn {
        let t = self.table;
        if t.blocks.len() < 3 {
            return None;
        }
        // `b` at the bottom, `a` on it, `c` on top.
        let (a, b, c) = (t.blocks[0], t.blocks[1], t.blocks[2]);
        let list = match how {
            0 => lexicon::TOWER_STEPS,
            1 => lexicon::TOWER_BOTTOM_UP,
            _ => lexicon::TOWER_TOP_DOWN,
        };
        let f = self.any(list);
        let text = f.replace("{a}", a).replace("{b}", b).replace("{c}", c);
        Some((self.frame(&text), Some(vec![on(a, b), on(c, a)])))
    }

    /// "put the blue block under the red one": the red block goes onto the blue.
    fn under(&mut self) -> Drawn {
        let t = self.table;
        let (a, b) = (t.blocks[0], t.blocks[1]);
        let f = self.any(lexicon::UNDER_FRAMES);
        let text = f.replace("{a}", a).replace("{b}", b);
        Some((self.frame(&text), Some(vec![on(a, b)])))
    }
}
