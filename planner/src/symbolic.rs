//! The table as symbols: which block is held, which rests in which bowl, on which block
//! or in which zone. Skill steps (`pick up the red block`, `place it in the green bowl`)
//! apply to it, and success predicates are evaluated on it.
//!
//! Two uses: `eval`'s planning success (the chosen steps, applied to the starting scene,
//! make every predicate true), and the planner's look-ahead before it moves anything
//! (is every step of the plan the language model has in mind one the skills can do?).
//! It reads only the step texts our skills' templates make; it never reads an
//! instruction.

use std::collections::BTreeMap;

use sayzen_schemas::vocab::{Predicate, Task, Zone, BOWL_HOLDS, DONE, TOWER_MAX};
use sayzen_schemas::{ObjectKind, WorldState};

/// A step: a skill task (the vocabulary's [`Task`], which reads the skills' own texts),
/// or "done".
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// A skill's task.
    Task(Task),
    /// `done`.
    Done,
}

impl Step {
    /// Reads a skill text or "done"; `None` for a text no template makes.
    pub fn parse(text: &str) -> Option<Step> {
        if text.trim() == DONE {
            return Some(Step::Done);
        }
        Task::parse(text).map(Step::Task)
    }
}

/// Where an object rests.
#[derive(Clone, Debug, PartialEq)]
pub enum Rest {
    /// On the table, where it started.
    Table,
    /// Inside a bowl.
    In(String),
    /// On top of a block.
    On(String),
    /// On the table, in a zone it was placed in.
    At(Zone),
}

/// The symbolic table.
#[derive(Clone, Debug, PartialEq)]
pub struct Symbolic {
    kinds: BTreeMap<String, ObjectKind>,
    rest: BTreeMap<String, Rest>,
    held: Option<String>,
}

/// Why a step cannot apply.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{step}`: {reason}")]
pub struct Infeasible {
    /// The step text.
    pub step: String,
    /// Why not.
    pub reason: String,
}

impl Symbolic {
    /// A table with `objects` (`red block`, `green bowl`: the kind is the last word),
    /// everything resting where it started, nothing held.
    pub fn new(objects: &[String]) -> Symbolic {
        let kinds = objects
            .iter()
            .map(|o| {
                let kind = if o.ends_with("bowl") {
                    ObjectKind::Bowl
                } else {
                    ObjectKind::Block
                };
                (o.clone(), kind)
            })
            .collect();
        let rest = objects.iter().map(|o| (o.clone(), Rest::Table)).collect();
        Symbolic {
            kinds,
            rest,
            held: None,
        }
    }

    /// The table of a world state: its objects, which one the gripper holds, and which
    /// blocks rest in a bowl or on another block (by the success predicates `in` and
    /// `on` on the state, so that an earlier plan's bowls and towers count: a covered
    /// block cannot be picked, a full bowl takes no more).
    pub fn from_state(state: &WorldState) -> Symbolic {
        let names: Vec<String> = state.objects.iter().map(|o| o.name.clone()).collect();
        let mut s = Symbolic::new(&names);
        for o in &state.objects {
            s.kinds.insert(o.name.clone(), o.kind);
        }
        for a in state.objects.iter().filter(|o| o.kind == ObjectKind::Block) {
            let rest = state.objects.iter().find_map(|b| {
                let (x, y) = (a.name.clone(), b.name.clone());
                match b.kind {
                    ObjectKind::Bowl if Predicate::In(x.clone(), y.clone()).holds(state) => {
                        Some(Rest::In(y))
                    }
                    ObjectKind::Block if Predicate::On(x, y.clone()).holds(state) => {
                        Some(Rest::On(y))
                    }
                    _ => None,
                }
            });
            if let Some(rest) = rest {
                s.rest.insert(a.name.clone(), rest);
            }
        }
        if let Some(h) = state.held.as_ref().filter(|h| s.kinds.contains_key(*h)) {
            s.rest.remove(h);
            s.held = Some(h.clone());
        }
        s
    }

    /// The held block, if any.
    pub fn held(&self) -> Option<&str> {
        self.held.as_deref()
    }

    fn kind(&self, name: &str) -> Option<ObjectKind> {
        self.kinds.get(name).copied()
    }

    /// Whether nothing rests on `block`.
    fn clear(&self, block: &str) -> bool {
        !self
            .rest
            .values()
            .any(|r| matches!(r, Rest::On(b) if b == block))
    }

    /// Why `step` cannot apply now, or `Ok` with what it is.
    pub fn check(&self, text: &str) -> Result<Step, Infeasible> {
        let no = |reason: &str| Infeasible {
            step: text.to_string(),
            reason: reason.to_string(),
        };
        let step = Step::parse(text).ok_or_else(|| no("no skill template makes this text"))?;
        let Step::Task(task) = &step else {
            return Ok(step);
        };
        match task {
            Task::Pick(b) => {
                if self.kind(b) != Some(ObjectKind::Block) {
                    return Err(no("no such block on the table"));
                }
                if self.held.is_some() {
                    return Err(no("the gripper already holds a block"));
                }
                if !self.clear(b) {
                    return Err(no("another block rests on it"));
                }
            }
            Task::PlaceIn(_) | Task::PlaceOn(_) | Task::PlaceAt(_) if self.held.is_none() => {
                return Err(no("the gripper holds nothing"));
            }
            Task::PlaceIn(b) => {
                if self.kind(b) != Some(ObjectKind::Bowl) {
                    return Err(no("no such bowl on the table"));
                }
            }
            Task::PlaceOn(b) => {
                if self.kind(b) != Some(ObjectKind::Block) {
                    return Err(no("no such block on the table"));
                }
                if self.held.as_deref() == Some(b.as_str()) {
                    return Err(no("that is the held block"));
                }
                if !self.clear(b) {
                    return Err(no("another block rests on it"));
                }
            }
            Task::PlaceAt(_) => {}
        }
        Ok(step)
    }

    /// Blocks in the tower whose top is `block`: itself and every block under it.
    fn storeys(&self, block: &str) -> usize {
        let mut n = 1;
        let mut at = block;
        while let Some(Rest::On(below)) = self.rest.get(at) {
            n += 1;
            at = below;
            if n > self.rest.len() {
                break; // a cycle no step can make; never loop on one
            }
        }
        n
    }

    /// Why `text`, a step the skills could take, asks for more than the sim holds: a
    /// bowl with [`BOWL_HOLDS`] blocks in it already, or a tower of more than
    /// [`TOWER_MAX`] blocks (the limits the scripted experts measure). `None` for every
    /// other step.
    pub fn beyond_limit(&self, text: &str) -> Option<String> {
        match Step::parse(text)? {
            Step::Task(Task::PlaceIn(b)) => {
                let inside = self.rest.values().filter(|r| **r == Rest::In(b.clone()));
                (inside.count() >= BOWL_HOLDS).then(|| {
                    format!(
                        "the {b} already holds {BOWL_HOLDS} blocks, as many as a bowl holds here"
                    )
                })
            }
            Step::Task(Task::PlaceOn(b)) if self.held.is_some() => {
                let storeys = self.storeys(&b) + 1;
                (storeys > TOWER_MAX).then(|| {
                    format!("a tower of {storeys} blocks does not stand here (at most {TOWER_MAX})")
                })
            }
            _ => None,
        }
    }

    /// Applies `text`: a pick makes the block held, a place puts the held block where it
    /// says. An infeasible step changes nothing.
    pub fn apply(&mut self, text: &str) -> Result<(), Infeasible> {
        let rest = match self.check(text)? {
            Step::Done => return Ok(()),
            Step::Task(Task::Pick(b)) => {
                self.rest.remove(&b);
                self.held = Some(b);
                return Ok(());
            }
            Step::Task(Task::PlaceIn(b)) => Rest::In(b),
            Step::Task(Task::PlaceOn(b)) => Rest::On(b),
            Step::Task(Task::PlaceAt(z)) => Rest::At(z),
        };
        // `check` made sure a block is held.
        if let Some(h) = self.held.take() {
            self.rest.insert(h, rest);
        }
        Ok(())
    }

    /// Whether `p` holds. `at` holds only for a block placed in that zone (where a
    /// block started is not known symbolically).
    pub fn holds(&self, p: &Predicate) -> bool {
        let rest = |a: &str| self.rest.get(a);
        match p {
            Predicate::In(a, b) => rest(a) == Some(&Rest::In(b.clone())),
            Predicate::On(a, b) => rest(a) == Some(&Rest::On(b.clone())),
            Predicate::Held(a) => self.held.as_deref() == Some(a.as_str()),
            Predicate::At(a, z) => rest(a) == Some(&Rest::At(*z)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Symbolic {
        Symbolic::new(&["red block".into(), "blue block".into(), "green bowl".into()])
    }

    fn pred(s: &str) -> Predicate {
        Predicate::parse(s).unwrap()
    }

    #[test]
    fn steps_parse_from_the_templates() {
        assert_eq!(
            Step::parse("pick up the red block"),
            Some(Step::Task(Task::Pick("red block".into())))
        );
        assert_eq!(
            Step::parse("place it on the left side"),
            Some(Step::Task(Task::PlaceAt(Zone::Left)))
        );
        assert_eq!(Step::parse("place it at the moon side"), None);
        assert_eq!(Step::parse("done"), Some(Step::Done));
        assert_eq!(Step::parse("make coffee"), None);
    }

    #[test]
    fn a_pick_and_a_place_make_the_predicates_true() {
        let mut t = table();
        assert!(!t.holds(&pred("in(red block, green bowl)")));
        t.apply("pick up the red block").unwrap();
        assert!(t.holds(&pred("held(red block)")));
        t.apply("place it in the green bowl").unwrap();
        assert!(t.holds(&pred("in(red block, green bowl)")));
        assert!(!t.holds(&pred("held(red block)")));
        t.apply("pick up the blue block").unwrap();
        t.apply("place it on the left side").unwrap();
        assert!(t.holds(&pred("at(blue block, left)")));
        assert!(!t.holds(&pred("at(blue block, right)")));
    }

    #[test]
    fn infeasible_steps_change_nothing() {
        let mut t = table();
        let before = t.clone();
        for s in [
            "place it in the green bowl",
            "pick up the purple block",
            "pick up the green bowl",
            "fly",
        ] {
            assert!(t.apply(s).is_err(), "{s}");
            assert_eq!(t, before);
        }
        t.apply("pick up the red block").unwrap();
        assert!(t.apply("pick up the blue block").is_err());
        assert!(t.apply("place it on the red block").is_err());
        assert!(t.apply("place it in the red bowl").is_err());
        t.apply("place it on the blue block").unwrap();
        assert!(t.holds(&pred("on(red block, blue block)")));
        // The blue block is covered now.
        assert!(t.apply("pick up the blue block").is_err());
    }

    #[test]
    fn a_held_block_in_the_state_is_held() {
        let state = WorldState {
            objects: vec![sayzen_schemas::ObjectState {
                name: "red block".into(),
                kind: ObjectKind::Block,
                color: "red".into(),
                pose: Default::default(),
            }],
            held: Some("red block".into()),
            ..Default::default()
        };
        let t = Symbolic::from_state(&state);
        assert_eq!(t.held(), Some("red block"));
        assert!(t.check("place it in the middle").is_ok());
    }

    #[test]
    fn a_fifth_block_in_a_bowl_and_a_fifth_storey_are_beyond_the_limits() {
        let blocks = ["red", "blue", "green", "yellow", "pink"].map(|c| format!("{c} block"));
        let mut objects = blocks.to_vec();
        objects.push("gray bowl".into());
        let mut t = Symbolic::new(&objects);
        for b in &blocks[..BOWL_HOLDS] {
            assert_eq!(t.beyond_limit("place it in the gray bowl"), None);
            t.apply(&format!("pick up the {b}")).unwrap();
            assert_eq!(t.beyond_limit("place it in the gray bowl"), None);
            t.apply("place it in the gray bowl").unwrap();
        }
        t.apply("pick up the pink block").unwrap();
        let why = t.beyond_limit("place it in the gray bowl").unwrap();
        assert!(
            why.contains("gray bowl") && why.contains("4 blocks"),
            "{why}"
        );
        // The limit is a reason to refuse, not infeasibility: the step still applies.
        assert!(t.check("place it in the gray bowl").is_ok());

        let mut t = Symbolic::new(&objects);
        for w in blocks.windows(2).take(TOWER_MAX - 1) {
            t.apply(&format!("pick up the {}", w[1])).unwrap();
            assert_eq!(t.beyond_limit(&format!("place it on the {}", w[0])), None);
            t.apply(&format!("place it on the {}", w[0])).unwrap();
        }
        t.apply("pick up the pink block").unwrap();
        let why = t.beyond_limit("place it on the yellow block").unwrap();
        assert!(why.contains("tower of 5"), "{why}");
        assert_eq!(t.beyond_limit("place it on the left side"), None);
        assert_eq!(t.beyond_limit("done"), None);
    }

    #[test]
    fn a_state_s_bowls_and_towers_are_read_from_its_poses() {
        let object = |name: &str, kind, at: [f64; 3]| sayzen_schemas::ObjectState {
            name: name.into(),
            kind,
            color: name.split(' ').next().unwrap_or_default().into(),
            pose: sayzen_schemas::Pose {
                position: at,
                ..Default::default()
            },
        };
        let state = WorldState {
            objects: vec![
                object("green bowl", ObjectKind::Bowl, [0.1, 0.1, 0.0]),
                object("red block", ObjectKind::Block, [0.1, 0.1, 0.028]),
                object("blue block", ObjectKind::Block, [-0.1, 0.0, 0.02]),
                object("pink block", ObjectKind::Block, [-0.1, 0.0, 0.06]),
            ],
            ..Default::default()
        };
        let t = Symbolic::from_state(&state);
        assert!(t.holds(&pred("in(red block, green bowl)")));
        assert!(t.holds(&pred("on(pink block, blue block)")));
        assert!(!t.holds(&pred("on(blue block, pink block)")));
        // The covered block cannot be picked; the top one can.
        assert!(t.check("pick up the blue block").is_err());
        assert!(t.check("pick up the pink block").is_ok());
    }
}
