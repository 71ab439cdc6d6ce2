//! What the language model reads: a fixed few-shot preamble, then the instruction and
//! the steps so far; and what it chooses from: every skill's templates filled with the
//! objects and zones of the world state, plus "done".
//!
//! The preamble's examples are our own sentences, not the evaluation suites', and name
//! colours the sim never gives an object (silver, white, black, beige, cyan, brown,
//! teal, violet, lime, gold), so that no example makes a real object's colour likelier
//! than another's (with "hand me the orange block" → "pick up the orange block, done",
//! the model ended orange-bowl plans after the pick). Each
//! candidate is scored as the continuation after "N." of the numbered step list, with a
//! leading space (so the tokenizer splits prefix and candidate where the prompt does).

use sayzen_schemas::vocab::{self, Task, DONE};
use sayzen_schemas::{ArgKind, ObjectKind, SkillSpec, WorldState};

/// The few-shot preamble, run once and kept.
pub const PREAMBLE: &str = "\
A robot arm on a table does one step at a time. Each step is one of its skills.
Human: hand me the silver block
Robot: 1. pick up the silver block, 2. done.
Human: set the white block down inside the black bowl
Robot: 1. pick up the white block, 2. place it in the black bowl, 3. done.
Human: make a tower with the beige block on the cyan block
Robot: 1. pick up the beige block, 2. place it on the cyan block, 3. done.
Human: the brown cube belongs on the left side
Robot: 1. pick up the brown block, 2. place it on the left side, 3. done.
Human: put the teal block in the violet bowl and the lime block in the gold bowl
Robot: 1. pick up the teal block, 2. place it in the violet bowl, 3. pick up the lime block, 4. place it in the gold bowl, 5. done.
Human: fly to the moon
Robot: 1. done.
";

/// The preamble of a tuned model: one line, no examples (the adapter was taught the
/// format instead).
pub const HEADER: &str =
    "A robot arm on a table does one step at a time. Each step is one of its skills.\n";

/// How the language model is prompted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// The base model: the few-shot [`PREAMBLE`], then the instruction and the steps.
    FewShot,
    /// A tuned model: the one-line [`HEADER`], then the table's objects
    /// ([`scene_line`]), the instruction and the steps.
    Scene,
}

impl Format {
    /// The name an adapter records (`few-shot`, `scene-1`).
    pub fn name(self) -> &'static str {
        match self {
            Format::FewShot => "few-shot",
            Format::Scene => "scene-1",
        }
    }

    /// The format called `name`.
    pub fn parse(name: &str) -> Option<Format> {
        [Format::FewShot, Format::Scene]
            .into_iter()
            .find(|f| f.name() == name)
    }

    /// What is run once and kept.
    pub fn preamble(self) -> &'static str {
        match self {
            Format::FewShot => PREAMBLE,
            Format::Scene => HEADER,
        }
    }

    /// The step's prompt after the preamble: for [`Format::Scene`] the table's objects
    /// first.
    pub fn step_prompt(self, scene: &[String], instruction: &str, history: &[String]) -> String {
        match self {
            Format::FewShot => step_prompt(instruction, history),
            Format::Scene => format!("{}{}", scene_line(scene), step_prompt(instruction, history)),
        }
    }
}

/// The names of the objects of `state`, as the prompt's scene.
pub fn scene_of(state: &WorldState) -> Vec<String> {
    state.objects.iter().map(|o| o.name.clone()).collect()
}

/// The table's objects in a fixed short form, blocks first, then bowls, each in name
/// order: `Table: blue block, red block, green bowl.` and a newline.
pub fn scene_line(objects: &[String]) -> String {
    let mut blocks: Vec<&str> = Vec::new();
    let mut bowls: Vec<&str> = Vec::new();
    for o in objects {
        if o.ends_with(" bowl") {
            bowls.push(o);
        } else {
            blocks.push(o);
        }
    }
    blocks.sort_unstable();
    bowls.sort_unstable();
    blocks.extend(bowls);
    format!("Table: {}.\n", blocks.join(", "))
}

/// The longest instruction a planner takes, in bytes.
pub const MAX_INSTRUCTION: usize = 1024;

/// Why an instruction cannot be planned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InstructionError {
    /// Empty, or longer than [`MAX_INSTRUCTION`] (its length without the blanks around).
    #[error("the instruction must be 1 to {MAX_INSTRUCTION} bytes (it is {0})")]
    Length(usize),
    /// A success predicate that does not parse.
    #[error(transparent)]
    Predicate(#[from] sayzen_schemas::vocab::VocabError),
}

/// The instruction without surrounding blanks, or why it cannot be planned (empty, or
/// longer than [`MAX_INSTRUCTION`]).
pub fn check_instruction(text: &str) -> Result<&str, InstructionError> {
    let t = text.trim();
    if t.is_empty() || t.len() > MAX_INSTRUCTION {
        return Err(InstructionError::Length(t.len()));
    }
    Ok(t)
}

/// A candidate step: which skill runs it and its text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Candidate {
    /// Skill name (empty for "done").
    pub skill: String,
    /// The skill text, e.g. `pick up the blue block`.
    pub text: String,
    /// False when the text names an object the robot knows of that is not on the table:
    /// the language model is asked about it, and its affordance is 0.
    pub present: bool,
}

/// The specs of the skills `names` with their own templates (what the skill actors
/// describe), for planning without asking them; unknown names are left out.
pub fn skill_specs(names: &[&str]) -> Vec<SkillSpec> {
    names
        .iter()
        .filter_map(|name| vocab::skill_spec(name))
        .collect()
}

/// Every skill's templates filled with the objects of `state` (blocks, bowls) and the
/// table's zones, in skill, template, object order, then "done". (The held block stays
/// one of them, its affordance says it cannot be placed on: left out, the share the
/// small model gives "place it on the <held> block" went, renormalised over the trie,
/// to placing on another block, and three dev-suite plans that had ended with "done"
/// placed the block instead.) When `absent` is set,
/// each template is also filled with every object the robot knows of whose colour is on
/// no object of the table ([`vocab::known_objects`], after the state's own, marked not
/// [`Candidate::present`]): an instruction that names a purple block the table lacks
/// then puts the language model's probability on a candidate no skill can do, instead of
/// on the nearest one that is there. (A green block beside a green bowl is left out: the
/// small model often writes the colour of the instruction's other object.)
pub fn candidates(skills: &[SkillSpec], state: &WorldState, absent: bool) -> Vec<Candidate> {
    let mut out = Vec::new();
    for s in skills {
        for (template, arg) in s.templates.iter().zip(&s.args) {
            let fill: Vec<(String, bool)> = match arg {
                ArgKind::Block | ArgKind::Bowl => {
                    let kind = if *arg == ArgKind::Block {
                        ObjectKind::Block
                    } else {
                        ObjectKind::Bowl
                    };
                    let mut here: Vec<(String, bool)> = state
                        .objects
                        .iter()
                        .filter(|o| o.kind == kind)
                        .map(|o| (o.name.clone(), true))
                        .collect();
                    if absent {
                        for k in vocab::known_objects(kind) {
                            let colour = k.split(' ').next().unwrap_or_default();
                            if !state
                                .objects
                                .iter()
                                .any(|o| o.name.split(' ').next() == Some(colour))
                            {
                                here.push((k, false));
                            }
                        }
                    }
                    here
                }
                // A zone's text is its task's, which reads as English for the middle
                // ("place it in the middle", not "at the middle side").
                ArgKind::Zone => vocab::ZONES
                    .iter()
                    .map(|z| (Task::PlaceAt(*z).text(), true))
                    .collect(),
            };
            for (f, present) in fill {
                let text = match arg {
                    ArgKind::Zone => f,
                    _ => template.replacen("{}", &f, 1),
                };
                if !out.iter().any(|c: &Candidate| c.text == text) {
                    out.push(Candidate {
                        skill: s.name.clone(),
                        text,
                        present,
                    });
                }
            }
        }
    }
    out.push(Candidate {
        skill: String::new(),
        text: DONE.into(),
        present: true,
    });
    out
}

/// The step's prompt after the preamble: the instruction, the steps so far, and the
/// number of the next one (`Robot: 1. pick up the red block, 2.`).
pub fn step_prompt(instruction: &str, history: &[String]) -> String {
    let mut p = format!("Human: {}\nRobot:", one_line(instruction));
    for (i, h) in history.iter().enumerate() {
        p.push_str(&format!(" {}. {},", i + 1, h));
    }
    p.push_str(&format!(" {}.", history.len() + 1));
    p
}

/// A candidate as the continuation of [`step_prompt`]: with its leading space.
pub fn continuation(text: &str) -> String {
    format!(" {text}")
}

/// The instruction on one line, without the characters that would break the prompt's
/// shape.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use sayzen_schemas::{ObjectState, Pose};

    fn obj(name: &str, kind: ObjectKind) -> ObjectState {
        ObjectState {
            name: name.into(),
            kind,
            color: name.split(' ').next().unwrap_or_default().into(),
            pose: Pose::default(),
        }
    }

    #[test]
    fn candidates_fill_every_template_and_end_with_done() {
        let skills = vec![
            SkillSpec {
                name: "pick".into(),
                templates: vec!["pick up the {}".into()],
                args: vec![ArgKind::Block],
                ..Default::default()
            },
            SkillSpec {
                name: "place".into(),
                templates: vec![
                    "place it in the {}".into(),
                    "place it on the {}".into(),
                    "place it on the {} side".into(),
                ],
                args: vec![ArgKind::Bowl, ArgKind::Block, ArgKind::Zone],
                ..Default::default()
            },
        ];
        let state = WorldState {
            objects: vec![
                obj("red block", ObjectKind::Block),
                obj("blue block", ObjectKind::Block),
                obj("green bowl", ObjectKind::Bowl),
            ],
            ..Default::default()
        };
        let c = candidates(&skills, &state, false);
        let texts: Vec<&str> = c.iter().map(|c| c.text.as_str()).collect();
        assert_eq!(
            texts,
            vec![
                "pick up the red block",
                "pick up the blue block",
                "place it in the green bowl",
                "place it on the red block",
                "place it on the blue block",
                "place it on the left side",
                "place it on the right side",
                "place it on the far side",
                "place it on the near side",
                "place it in the middle",
                "done"
            ]
        );
        assert_eq!(c[0].skill, "pick");
        assert_eq!(c[2].skill, "place");
        assert_eq!(c.last().map(|c| c.skill.as_str()), Some(""));
        assert!(c.iter().all(|c| c.present));

        // With absent objects: after the state's own, every colour no object has.
        let c = candidates(&skills, &state, true);
        let absent: Vec<&str> = c
            .iter()
            .filter(|c| !c.present)
            .map(|c| c.text.as_str())
            .collect();
        assert!(absent.contains(&"pick up the purple block"));
        assert!(absent.contains(&"place it in the orange bowl"));
        // Red, blue and green are on the table (green as a bowl): never absent.
        for colour in ["red", "blue", "green"] {
            assert!(!absent.iter().any(|t| t.contains(colour)), "{colour}");
        }
        let present: Vec<&str> = c
            .iter()
            .filter(|c| c.present)
            .map(|c| c.text.as_str())
            .collect();
        assert_eq!(present, texts);
    }

    #[test]
    fn instructions_are_trimmed_and_bounded() {
        assert_eq!(check_instruction("  lift it \n"), Ok("lift it"));
        assert!(check_instruction(" \t").is_err());
        assert!(check_instruction(&"a".repeat(MAX_INSTRUCTION + 1)).is_err());
    }

    #[test]
    fn the_prompt_numbers_the_steps() {
        assert_eq!(
            step_prompt("put the  blue block\nin the bowl", &[]),
            "Human: put the blue block in the bowl\nRobot: 1."
        );
        assert_eq!(
            step_prompt("x", &["pick up the red block".into()]),
            "Human: x\nRobot: 1. pick up the red block, 2."
        );
        assert!(PREAMBLE.ends_with('\n'));
    }
}
