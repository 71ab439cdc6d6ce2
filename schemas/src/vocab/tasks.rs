//! The skills, their language templates, and the tasks those templates make: what the
//! planner fills, what a skill actor accepts, what an expert is asked, what training
//! pairs with a demonstration.

use crate::{ArgKind, SkillSpec, WorldState};

use super::predicates::{Predicate, Zone};

/// The skills, in the order the planner asks them.
pub const SKILLS: [&str; 2] = ["pick", "place"];

/// The candidate that ends a plan.
pub const DONE: &str = "done";

/// The language templates of a skill, with each one's argument kind: what
/// [`Task::parse`] reads and [`Task::text`] writes. `None` for an unknown skill.
pub fn templates(skill: &str) -> Option<(Vec<String>, Vec<ArgKind>)> {
    let t = |v: &[(&str, ArgKind)]| {
        (
            v.iter().map(|(s, _)| s.to_string()).collect(),
            v.iter().map(|(_, a)| *a).collect(),
        )
    };
    match skill {
        "pick" => Some(t(&[("pick up the {}", ArgKind::Block)])),
        "place" => Some(t(&[
            ("place it in the {}", ArgKind::Bowl),
            ("place it on the {}", ArgKind::Block),
            ("place it on the {} side", ArgKind::Zone),
        ])),
        _ => None,
    }
}

/// The spec a skill actor describes itself with (header left default); `None` for an
/// unknown skill.
pub fn skill_spec(skill: &str) -> Option<SkillSpec> {
    let (templates, args) = templates(skill)?;
    Some(SkillSpec {
        name: skill.to_string(),
        templates,
        args,
        ..Default::default()
    })
}

/// The kinds of task, in the order of their ids: what one-hot conditioning, reports and
/// tallies number them by. [`Task::kind`] gives a task's.
pub const TASK_KINDS: [TaskKind; 4] = [
    TaskKind::Pick,
    TaskKind::PlaceIn,
    TaskKind::PlaceOn,
    TaskKind::PlaceAt,
];

/// The kind of a [`Task`]: which template it fills.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TaskKind {
    /// `pick up the X`.
    Pick,
    /// `place it in the Y`.
    PlaceIn,
    /// `place it on the Y`.
    PlaceOn,
    /// `place it on the SIDE side`, `place it in the middle`.
    PlaceAt,
}

impl TaskKind {
    /// Its id: its place in [`TASK_KINDS`].
    pub fn id(self) -> usize {
        TASK_KINDS.iter().position(|k| *k == self).unwrap_or(0)
    }

    /// Its name in reports (`pick`, `place-in`, `place-on`, `place-at`).
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Pick => "pick",
            TaskKind::PlaceIn => "place-in",
            TaskKind::PlaceOn => "place-on",
            TaskKind::PlaceAt => "place-at",
        }
    }

    /// The skill that carries it out.
    pub fn skill(self) -> &'static str {
        match self {
            TaskKind::Pick => SKILLS[0],
            _ => SKILLS[1],
        }
    }
}

/// What a skill is asked to do.
#[derive(Clone, Debug, PartialEq)]
pub enum Task {
    /// Pick up the named block.
    Pick(String),
    /// Place the held block in the named bowl.
    PlaceIn(String),
    /// Place the held block on the named block.
    PlaceOn(String),
    /// Place the held block in a zone of the table.
    PlaceAt(Zone),
}

impl Task {
    /// Parses a skill text: `pick up the X`, `place it in the Y`, `place it on the Y`,
    /// `place it on the SIDE side` (far, near, left, right; also `at the`, and the
    /// predicates' zone words `top` and `bottom` of older recordings), `place it in the
    /// middle`. These are the skills' own templates, not free instructions.
    pub fn parse(text: &str) -> Option<Task> {
        let t = text.trim().to_lowercase();
        let t = t.trim_end_matches('.');
        if let Some(x) = t.strip_prefix("pick up the ") {
            return Some(Task::Pick(x.trim().to_string()));
        }
        if t == "place it in the middle" {
            return Some(Task::PlaceAt(Zone::Middle));
        }
        if let Some(z) = t
            .strip_prefix("place it at the ")
            .or_else(|| t.strip_prefix("place it on the "))
            .and_then(|r| r.strip_suffix(" side"))
            .and_then(|z| Zone::parse(z.trim()))
        {
            return Some(Task::PlaceAt(z));
        }
        if t.starts_with("place it at the ") {
            return None;
        }
        if let Some(y) = t.strip_prefix("place it in the ") {
            return Some(Task::PlaceIn(y.trim().to_string()));
        }
        if let Some(y) = t.strip_prefix("place it on the ") {
            return Some(Task::PlaceOn(y.trim().to_string()));
        }
        None
    }

    /// The object the task names (the block to pick, the bowl or block to place on);
    /// none for a zone.
    pub fn object(&self) -> Option<&str> {
        match self {
            Task::Pick(x) | Task::PlaceIn(x) | Task::PlaceOn(x) => Some(x),
            Task::PlaceAt(_) => None,
        }
    }

    /// Its kind.
    pub fn kind(&self) -> TaskKind {
        match self {
            Task::Pick(_) => TaskKind::Pick,
            Task::PlaceIn(_) => TaskKind::PlaceIn,
            Task::PlaceOn(_) => TaskKind::PlaceOn,
            Task::PlaceAt(_) => TaskKind::PlaceAt,
        }
    }

    /// The skill that carries the task out.
    pub fn skill(&self) -> &'static str {
        self.kind().skill()
    }

    /// The skill text of this task.
    pub fn text(&self) -> String {
        match self {
            Task::Pick(x) => format!("pick up the {x}"),
            Task::PlaceIn(y) => format!("place it in the {y}"),
            Task::PlaceOn(y) => format!("place it on the {y}"),
            Task::PlaceAt(Zone::Middle) => "place it in the middle".to_string(),
            Task::PlaceAt(z) => format!("place it on the {} side", z.side()),
        }
    }

    /// The predicate that says the task is done, given the block that is held for places.
    pub fn goal(&self, held: &str) -> Predicate {
        match self {
            Task::Pick(x) => Predicate::Held(x.clone()),
            Task::PlaceIn(y) => Predicate::In(held.to_string(), y.clone()),
            Task::PlaceOn(y) => Predicate::On(held.to_string(), y.clone()),
            Task::PlaceAt(z) => Predicate::At(held.to_string(), *z),
        }
    }

    /// Whether `state` shows the task done, `held` the block held when it began (a place
    /// with nothing held does nothing).
    pub fn done_in(&self, held: Option<&str>, state: &WorldState) -> bool {
        match (self, held) {
            (Task::Pick(_), _) => self.goal("").holds(state),
            (_, Some(h)) => self.goal(h).holds(state),
            (_, None) => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_template_reads_back_as_its_skill() {
        for skill in SKILLS {
            let (templates, _) = templates(skill).unwrap();
            for t in templates {
                let text = t.replacen("{}", "left", 1);
                let task = Task::parse(&text).unwrap_or_else(|| panic!("{text}"));
                assert_eq!(task.skill(), skill, "{text}");
            }
        }
        assert_eq!(
            Task::parse("place it in the middle"),
            Some(Task::PlaceAt(Zone::Middle))
        );
        assert_eq!(
            Task::parse("place it on the far side"),
            Some(Task::PlaceAt(Zone::Top))
        );
        assert_eq!(
            Task::parse("place it at the bottom side"),
            Some(Task::PlaceAt(Zone::Bottom))
        );
        assert_eq!(Task::parse("place it at the moon side"), None);
        for z in super::super::predicates::ZONES {
            assert_eq!(
                Task::parse(&Task::PlaceAt(z).text()),
                Some(Task::PlaceAt(z))
            );
        }
        assert_eq!(Task::parse("fly"), None);
        // Each kind's id is its place, and its skill is one of the skills.
        for (i, k) in TASK_KINDS.iter().enumerate() {
            assert_eq!(k.id(), i);
            assert!(SKILLS.contains(&k.skill()), "{k:?}");
        }
        assert_eq!(Task::PlaceAt(Zone::Left).kind().name(), "place-at");
        assert!(skill_spec("push").is_none());
    }
}
