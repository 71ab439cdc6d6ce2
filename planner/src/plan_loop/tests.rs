//! Whole plans driven with inputs alone: no model, no bus.

use sayzen_schemas::{ObjectKind, ObjectState, Pose};

use super::*;
use crate::prompt::skill_specs;

const PICK: &str = "pick up the red block";
const PLACE: &str = "place it in the green bowl";

fn obj(name: &str, kind: ObjectKind, position: [f64; 3]) -> ObjectState {
    ObjectState {
        name: name.into(),
        kind,
        color: name.split(' ').next().unwrap_or_default().into(),
        pose: Pose {
            position,
            orientation: [0.0, 0.0, 0.0, 1.0],
        },
    }
}

/// A red block beside a green bowl; `in_bowl`: the block rests in it.
fn world(in_bowl: bool) -> WorldState {
    let block = if in_bowl {
        [0.1, 0.1, 0.03]
    } else {
        [-0.1, 0.0, 0.02]
    };
    WorldState {
        objects: vec![
            obj("red block", ObjectKind::Block, block),
            obj("green bowl", ObjectKind::Bowl, [0.1, 0.1, 0.0]),
        ],
        ..Default::default()
    }
}

/// Scores that put nearly all the model's probability on `prefs[0]`, most of the rest
/// on `prefs[1]`.
fn scores_for(texts: &[String], prefs: &[&str]) -> Vec<CandidateLp> {
    texts
        .iter()
        .map(|t| {
            let lp = match prefs.iter().position(|p| p == t) {
                Some(0) => -0.1,
                Some(_) => -2.0,
                None => -9.0,
            };
            CandidateLp {
                logprob: lp,
                tokens: 4,
                worst_gap: 0.0,
                constrained: lp,
            }
        })
        .collect()
}

/// The default plan settings with `retries` failed steps allowed.
fn with_retries(retries: u32) -> PlanConfig {
    PlanConfig {
        select: SelectConfig {
            retries,
            ..Default::default()
        },
        ..Default::default()
    }
}

struct Drive {
    plan: PlanLoop,
    next: Request,
    notes: Vec<Note>,
}

impl Drive {
    fn new(cfg: PlanConfig, success: &[&str]) -> Drive {
        let success = success
            .iter()
            .map(|p| Predicate::parse(p).unwrap())
            .collect();
        let (plan, next) = PlanLoop::new("p1", "put the red block in the green bowl", success, cfg);
        Drive {
            plan,
            next,
            notes: Vec::new(),
        }
    }

    fn feed(&mut self, input: Input) -> &Request {
        let step = self
            .plan
            .handle(input)
            .expect("the input answers the request");
        self.notes.extend(step.notes);
        self.next = step.next;
        &self.next
    }

    /// Answers specs, the world, a look-ahead that goes ahead and affordances of 1 until
    /// the plan asks for scores; returns the texts to score.
    fn answer_until_scores(&mut self, world: &WorldState) -> Vec<String> {
        loop {
            let input = match &self.next {
                Request::Describe(names) => {
                    let names: Vec<&str> = names.iter().map(String::as_str).collect();
                    Input::Described(skill_specs(&names))
                }
                Request::ReadState => Input::State(world.clone()),
                Request::LookAhead(_) => Input::LookedAhead(Lookahead {
                    steps: Vec::new(),
                    refusal: None,
                    question: None,
                }),
                Request::Affordances(asks) => {
                    Input::Affordances(asks.iter().map(|a| vec![1.0; a.texts.len()]).collect())
                }
                Request::Score { texts, .. } => return texts.clone(),
                other => panic!("unexpected {other:?}"),
            };
            self.feed(input);
        }
    }

    /// Scores the next step with the model's preferences `prefs`; returns the request
    /// after it.
    fn choose(&mut self, world: &WorldState, prefs: &[&str]) -> &Request {
        let texts = self.answer_until_scores(world);
        self.feed(Input::Scores(scores_for(&texts, prefs)))
    }

    fn goal(&self) -> GoalOrder {
        match &self.next {
            Request::StartGoal(g) | Request::AwaitGoal(g) | Request::CancelGoal(g) => g.clone(),
            other => panic!("no goal: {other:?}"),
        }
    }

    fn run_goal(&mut self, outcome: Outcome) -> &Request {
        self.feed(Input::GoalStarted {
            instance: Some("z1".into()),
        });
        self.feed(Input::GoalEnded {
            outcome,
            reason: None,
        })
    }

    /// The skill instance running the goal died under it: a failed step.
    fn instance_died(&mut self) {
        self.feed(Input::GoalStarted { instance: None });
        self.feed(Input::GoalEnded {
            outcome: Outcome::Failed,
            reason: Some("the pick actor z1 that ran goal p1-0 is gone".into()),
        });
    }

    fn finished(&self) -> PlanStatus {
        match &self.next {
            Request::Finished(s) => s.clone(),
            other => panic!("not finished: {other:?}"),
        }
    }

    fn events(&self) -> Vec<&PlanEventKind> {
        self.notes
            .iter()
            .filter_map(|n| match n {
                Note::Event(e) => Some(e),
                Note::Status(_) => None,
            })
            .collect()
    }
}

#[test]
fn a_plan_picks_places_ends_with_done_and_checks_its_predicates() {
    let mut d = Drive::new(PlanConfig::default(), &["in(red block, green bowl)"]);
    d.choose(&world(false), &[PICK]);
    let g = d.goal();
    assert_eq!((g.skill.as_str(), g.text.as_str()), ("pick", PICK));
    assert_eq!(g.goal_id, "p1-0");
    assert_eq!(d.run_goal(Outcome::Succeeded), &Request::ReadState);
    // The look-ahead runs once: the second step goes straight to affordances.
    d.feed(Input::State(world(false)));
    assert!(matches!(d.next, Request::Affordances(_)));
    d.choose(&world(false), &[PLACE]);
    assert_eq!(d.goal().skill, "place");
    d.run_goal(Outcome::Succeeded);
    // The model now sees both steps as done.
    d.feed(Input::State(world(true)));
    d.feed(Input::Affordances(match &d.next {
        Request::Affordances(a) => a.iter().map(|a| vec![1.0; a.texts.len()]).collect(),
        _ => unreachable!(),
    }));
    let Request::Score { history, texts, .. } = d.next.clone() else {
        panic!("{:?}", d.next)
    };
    assert_eq!(history, [PICK, PLACE]);
    assert_eq!(
        d.feed(Input::Scores(scores_for(&texts, &[DONE, PICK]))),
        &Request::FinalWorld
    );
    d.feed(Input::FinalState(world(true)));
    let s = d.finished();
    assert_eq!(s.state, PlanState::Succeeded);
    assert_eq!(s.steps.len(), 3);
    assert_eq!(s.steps[0].goal_id.as_deref(), Some("p1-0"));
    let kinds: Vec<&str> = d
        .events()
        .iter()
        .map(|e| match e {
            PlanEventKind::PlanStarted { .. } => "started",
            PlanEventKind::StepChosen { .. } => "chosen",
            PlanEventKind::StepStarted { .. } => "goal",
            PlanEventKind::StepFinished { .. } => "finished",
            PlanEventKind::Question { .. } => "question",
            PlanEventKind::Answered { .. } => "answered",
            PlanEventKind::PlanDone { .. } => "done",
        })
        .collect();
    assert_eq!(
        kinds,
        ["started", "chosen", "goal", "finished", "chosen", "goal", "finished", "chosen", "done"]
    );
    // Nothing after the end.
    assert!(d.plan.handle(Input::Cancel).is_err());
}

#[test]
fn unmet_predicates_fail_a_plan_that_ended_with_done() {
    let mut d = Drive::new(PlanConfig::default(), &["in(red block, green bowl)"]);
    d.choose(&world(false), &[PICK]);
    d.run_goal(Outcome::Succeeded);
    d.choose(&world(false), &[DONE]);
    d.feed(Input::FinalState(world(false)));
    let s = d.finished();
    assert!(
        matches!(&s.state, PlanState::Failed { reason } if reason.contains("in(red block, green bowl) does not hold")),
        "{:?}",
        s.state
    );
}

#[test]
fn a_failed_step_is_scored_again_and_retried_within_the_budget() {
    let mut d = Drive::new(with_retries(1), &[]);
    d.choose(&world(false), &[PICK]);
    // The skill instance died under the goal: a failed step, not a failed plan.
    d.instance_died();
    assert_eq!(d.next, Request::ReadState);
    let texts = d.answer_until_scores(&world(false));
    // A failed step is no history, and "done" is still ruled out.
    let Request::Score { history, .. } = &d.next else {
        unreachable!()
    };
    assert!(history.is_empty());
    d.feed(Input::Scores(scores_for(&texts, &[DONE, PICK])));
    let retry = d.goal();
    assert_eq!((retry.index, retry.text.as_str()), (1, PICK));
    assert_eq!(retry.goal_id, "p1-1");
    d.run_goal(Outcome::Failed);
    let s = d.finished();
    assert!(
        matches!(&s.state, PlanState::Failed { reason } if reason.contains("2 failed steps, 1 allowed")),
        "{:?}",
        s.state
    );
}

#[test]
fn a_failed_step_whose_effect_the_world_shows_counts_as_done() {
    let mut d = Drive::new(with_retries(2), &[]);
    d.choose(&world(false), &[PICK]);
    // The pick's skill died after its grasp: the step failed, the block is held.
    d.instance_died();
    let held = WorldState {
        held: Some("red block".into()),
        ..world(false)
    };
    let texts = d.answer_until_scores(&held);
    let Request::Score { history, .. } = &d.next else {
        unreachable!()
    };
    assert_eq!(history, &[PICK.to_string()]);
    d.feed(Input::Scores(scores_for(&texts, &[PLACE])));
    assert_eq!(d.goal().text, PLACE);
    // The place's skill died too, after the release: the block rests in the bowl.
    d.run_goal(Outcome::Failed);
    d.answer_until_scores(&world(true));
    let Request::Score { history, .. } = &d.next else {
        unreachable!()
    };
    assert_eq!(history, &[PICK.to_string(), PLACE.to_string()]);
}

#[test]
fn the_look_ahead_refuses_before_anything_moves() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.feed(Input::Described(skill_specs(&SKILLS)));
    d.feed(Input::State(world(false)));
    let Request::LookAhead(job) = &d.next else {
        panic!("{:?}", d.next)
    };
    assert!(job.absent);
    assert_eq!(job.state, world(false));
    let reason = "refused: there is no purple block on the table".to_string();
    d.feed(Input::LookedAhead(Lookahead {
        steps: Vec::new(),
        refusal: Some(reason.clone()),
        question: None,
    }));
    let s = d.finished();
    assert_eq!(s.state, PlanState::Failed { reason });
    assert!(s.steps.is_empty());
    assert!(!d
        .events()
        .iter()
        .any(|e| matches!(e, PlanEventKind::StepStarted { .. })));
}

#[test]
fn without_a_look_ahead_done_first_is_a_refusal() {
    let cfg = PlanConfig {
        lookahead: None,
        ..Default::default()
    };
    let mut d = Drive::new(cfg, &[]);
    d.choose(&world(false), &[DONE]);
    let s = d.finished();
    assert!(
        matches!(&s.state, PlanState::Failed { reason } if reason.starts_with("refused")),
        "{:?}",
        s.state
    );
}

#[test]
fn with_a_look_ahead_done_is_no_first_step() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.choose(&world(false), &[DONE, PICK]);
    assert_eq!(d.goal().text, PICK);
    let chosen = d.events().into_iter().find_map(|e| match e {
        PlanEventKind::StepChosen { done_ruled_out, .. } => Some(*done_ruled_out),
        _ => None,
    });
    assert_eq!(chosen, Some(true));
}

#[test]
fn a_cancel_mid_step_cancels_the_goal_then_the_plan() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.choose(&world(false), &[PICK]);
    d.feed(Input::GoalStarted { instance: None });
    let g = d.goal();
    assert_eq!(d.feed(Input::Cancel), &Request::CancelGoal(g));
    // A second cancel while the goal is being cancelled is refused, and changes nothing.
    assert!(d.plan.handle(Input::Cancel).is_err());
    d.feed(Input::GoalEnded {
        outcome: Outcome::Cancelled,
        reason: None,
    });
    assert_eq!(d.finished().state, PlanState::Cancelled);
}

#[test]
fn a_cancel_between_steps_ends_the_plan_at_once() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.choose(&world(false), &[PICK]);
    d.run_goal(Outcome::Succeeded);
    assert_eq!(d.next, Request::ReadState);
    d.feed(Input::Cancel);
    assert_eq!(d.finished().state, PlanState::Cancelled);
}

#[test]
fn a_lost_sim_fails_the_plan() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.choose(&world(false), &[PICK]);
    d.feed(Input::GoalStarted { instance: None });
    d.feed(Input::Failed("the sim is gone".into()));
    assert_eq!(
        d.finished().state,
        PlanState::Failed {
            reason: "the sim is gone".into()
        }
    );
}

#[test]
fn inputs_that_answer_nothing_asked_change_nothing() {
    let mut d = Drive::new(PlanConfig::default(), &[]);
    let before = d.next.clone();
    let e = d.plan.handle(Input::State(world(false))).unwrap_err();
    assert!(e.to_string().contains("the skills' specs"), "{e}");
    assert_eq!(d.next, before);
    // Affordances of the wrong length fail the plan with the skill named.
    d.answer_until_scores(&world(false));
    let mut d = Drive::new(PlanConfig::default(), &[]);
    d.feed(Input::Described(skill_specs(&SKILLS)));
    d.feed(Input::State(world(false)));
    d.feed(Input::LookedAhead(Lookahead {
        steps: Vec::new(),
        refusal: None,
        question: None,
    }));
    d.feed(Input::Affordances(vec![vec![], vec![]]));
    assert!(matches!(
        &d.finished().state,
        PlanState::Failed { reason } if reason.contains("skill pick answered 0 affordances")
    ));
}

#[test]
fn the_language_model_alone_asks_no_affordances() {
    let cfg = PlanConfig {
        affordances: false,
        lookahead: None,
        ..Default::default()
    };
    let mut d = Drive::new(cfg, &[]);
    d.feed(Input::Described(skill_specs(&SKILLS)));
    d.feed(Input::State(world(false)));
    assert!(matches!(d.next, Request::Score { .. }), "{:?}", d.next);
}

/// A red and a blue block beside a green bowl.
fn two_blocks() -> WorldState {
    let mut w = world(false);
    w.objects
        .push(obj("blue block", ObjectKind::Block, [0.1, -0.1, 0.02]));
    w
}

#[test]
fn a_question_waits_for_its_answer_which_pins_the_step() {
    let mut d = Drive::new(PlanConfig::default(), &["in(blue block, green bowl)"]);
    d.feed(Input::Described(skill_specs(&SKILLS)));
    d.feed(Input::State(two_blocks()));
    let options = vec![
        "pick up the red block".to_string(),
        "pick up the blue block".into(),
    ];
    let q = Question {
        step: 0,
        history: Vec::new(),
        options: options.clone(),
    };
    d.feed(Input::LookedAhead(Lookahead {
        steps: Vec::new(),
        refusal: None,
        question: Some(q.clone()),
    }));
    assert_eq!(d.next, Request::AwaitAnswer(q.clone()));
    let Some(Note::Status(s)) = d.notes.iter().rev().find(|n| matches!(n, Note::Status(_))) else {
        panic!("no status")
    };
    assert_eq!(
        s.state,
        PlanState::Asking {
            question: q.text(),
            options: options.clone()
        }
    );
    assert!(d
        .events()
        .iter()
        .any(|e| matches!(e, PlanEventKind::Question { .. })));
    // An option the question does not have changes nothing.
    let before = d.next.clone();
    assert!(d.plan.handle(Input::Answer(Some(2))).is_err());
    assert_eq!(d.next, before);
    // The answer runs the look-ahead again with the step pinned.
    d.feed(Input::Answer(Some(1)));
    let Request::LookAhead(job) = &d.next else {
        panic!("{:?}", d.next)
    };
    assert_eq!(
        job.answers,
        [Answer {
            step: 0,
            text: options[1].clone()
        }]
    );
    d.feed(Input::LookedAhead(Lookahead {
        steps: Vec::new(),
        refusal: None,
        question: None,
    }));
    d.feed(Input::Affordances(match &d.next {
        Request::Affordances(a) => a.iter().map(|a| vec![1.0; a.texts.len()]).collect(),
        other => panic!("{other:?}"),
    }));
    let Request::Score { texts, .. } = d.next.clone() else {
        panic!("{:?}", d.next)
    };
    // The model prefers the red block; the user's answer wins.
    d.feed(Input::Scores(scores_for(&texts, &[PICK])));
    assert_eq!(d.goal().text, "pick up the blue block");
}

#[test]
fn none_of_the_options_refuses_and_a_cancel_while_asking_cancels() {
    for input in [Input::Answer(None), Input::Cancel] {
        let mut d = Drive::new(PlanConfig::default(), &[]);
        d.feed(Input::Described(skill_specs(&SKILLS)));
        d.feed(Input::State(two_blocks()));
        let q = Question {
            step: 0,
            history: Vec::new(),
            options: vec![
                "pick up the red block".into(),
                "pick up the blue block".into(),
            ],
        };
        d.feed(Input::LookedAhead(Lookahead {
            steps: Vec::new(),
            refusal: None,
            question: Some(q),
        }));
        let cancel = input == Input::Cancel;
        d.feed(input);
        let s = d.finished();
        if cancel {
            assert_eq!(s.state, PlanState::Cancelled);
        } else {
            assert!(
                matches!(&s.state, PlanState::Failed { reason } if reason.starts_with("refused: no option was chosen")),
                "{:?}",
                s.state
            );
        }
        assert!(s.steps.is_empty());
    }
}
