//! One step's scores and selection, and a plan's state machine, driven by hand.

use super::*;

fn input(text: &str, logprob: f64, tokens: usize, affordance: f64) -> CandidateInput {
    CandidateInput {
        text: text.into(),
        logprob,
        tokens,
        constrained: logprob,
        affordance,
    }
}

#[test]
fn the_score_is_normalised_likelihood_times_affordance() {
    let t = score_table(
        &[
            input("pick up the red block", -2.0, 5, 1.0),
            input("pick up the blue block", -1.0, 5, 0.0),
            input(DONE, -3.0, 1, 1.0),
        ],
        Normalise::Sum,
    );
    let sum: f64 = t.iter().map(|c| c.llm_prob).sum();
    assert!((sum - 1.0).abs() < 1e-12);
    assert!(t[1].llm_prob > t[0].llm_prob);
    // The likelier text is infeasible: the feasible one wins.
    assert_eq!(best(&t), Some(0));
    assert_eq!(t[1].score, 0.0);
    // Length normalisation: "done" has one token, so its mean is its sum.
    let m = score_table(
        &[input("a b c d", -4.0, 4, 1.0), input(DONE, -2.0, 1, 1.0)],
        Normalise::Mean,
    );
    assert_eq!(best(&m), Some(0));
    let s = score_table(
        &[input("a b c d", -4.0, 4, 1.0), input(DONE, -2.0, 1, 1.0)],
        Normalise::Sum,
    );
    assert_eq!(best(&s), Some(1));
}

#[test]
fn a_refusal_ends_the_plan_only_before_the_first_step() {
    let (mut plan, _) = Plan::new(SelectConfig::default());
    let cmd = plan.handle(Event::Refuse("no".into())).unwrap();
    assert_eq!(
        cmd,
        Command::Finish(PlanState::Failed {
            reason: "no".into()
        })
    );
    let (mut plan, _) = Plan::new(SelectConfig::default());
    let table = score_table(
        &[
            input("pick up the red block", -1.0, 5, 1.0),
            input(DONE, -3.0, 1, 1.0),
        ],
        Normalise::Sum,
    );
    plan.handle(Event::Scored(table)).unwrap();
    assert!(plan.handle(Event::Refuse("late".into())).is_err());
    plan.handle(Event::StepFinished(Outcome::Succeeded))
        .unwrap();
    assert!(plan.handle(Event::Refuse("late".into())).is_err());
}

#[test]
fn done_can_be_ruled_out() {
    let mut i = vec![
        input("pick up the red block", -3.0, 5, 1.0),
        input(DONE, -1.0, 1, 1.0),
    ];
    rule_out_done(&mut i);
    assert_eq!(i[0].affordance, 1.0);
    assert_eq!(best(&score_table(&i, Normalise::Sum)), Some(0));
}

#[test]
fn done_is_always_feasible() {
    let i = candidate_inputs(
        vec!["pick up the red block".into(), DONE.into()],
        &[
            CandidateLp {
                logprob: -1.0,
                tokens: 5,
                worst_gap: 0.0,
                constrained: -0.5,
            },
            CandidateLp {
                logprob: -2.0,
                tokens: 1,
                worst_gap: 0.0,
                constrained: -1.0,
            },
        ],
        &[0.3, 0.0],
    );
    assert_eq!(i[0].affordance, 0.3);
    assert_eq!(i[1].affordance, 1.0);
    assert_eq!(i[1].tokens, 1);
}

#[test]
fn bad_numbers_do_not_win() {
    let t = score_table(
        &[
            input("x", f64::NAN, 1, 1.0),
            input("y", -1.0, 1, f64::NAN),
            input("z", -1.0, 1, 2.0),
        ],
        Normalise::Sum,
    );
    assert!(t.iter().all(|c| (0.0..=1.0).contains(&c.affordance)));
    assert!(t[1].score == 0.0);
}

fn table(rows: &[(&str, f64)]) -> Vec<ScoredCandidate> {
    rows.iter()
        .map(|(t, s)| ScoredCandidate {
            text: t.to_string(),
            score: *s,
            ..Default::default()
        })
        .collect()
}

#[test]
fn a_plan_runs_its_steps_then_done() {
    let (mut plan, cmd) = Plan::new(SelectConfig::default());
    assert_eq!(cmd, Command::Score);
    let cmd = plan
        .handle(Event::Scored(table(&[
            ("pick up the blue block", 0.6),
            (DONE, 0.1),
        ])))
        .unwrap();
    assert_eq!(
        cmd,
        Command::Start {
            index: 0,
            text: "pick up the blue block".into()
        }
    );
    assert_eq!(plan.state(), &PlanState::Executing { step: 0 });
    // A result while executing, not a score table.
    assert!(plan.handle(Event::Scored(table(&[(DONE, 1.0)]))).is_err());
    assert_eq!(
        plan.handle(Event::StepFinished(Outcome::Succeeded))
            .unwrap(),
        Command::Score
    );
    let cmd = plan
        .handle(Event::Scored(table(&[
            ("place it in the green bowl", 0.5),
            (DONE, 0.2),
        ])))
        .unwrap();
    assert!(matches!(cmd, Command::Start { index: 1, .. }));
    plan.handle(Event::StepFinished(Outcome::Succeeded))
        .unwrap();
    let cmd = plan
        .handle(Event::Scored(table(&[
            ("pick up the blue block", 0.1),
            (DONE, 0.8),
        ])))
        .unwrap();
    assert_eq!(cmd, Command::Finish(PlanState::Succeeded));
    assert_eq!(plan.steps().len(), 3);
    assert_eq!(plan.steps()[0].outcome, Some(Outcome::Succeeded));
    // Nothing after the end.
    assert!(plan.handle(Event::Cancel).is_err());
    assert_eq!(plan.state(), &PlanState::Succeeded);
}

#[test]
fn an_infeasible_instruction_is_refused_before_anything_moves() {
    let (mut plan, _) = Plan::new(SelectConfig::default());
    let cmd = plan
        .handle(Event::Scored(table(&[
            ("pick up the red block", 0.01),
            (DONE, 0.002),
        ])))
        .unwrap();
    assert!(
        matches!(&cmd, Command::Finish(PlanState::Failed { reason }) if reason.starts_with("refused")),
        "{cmd:?}"
    );
    let (mut plan, _) = Plan::new(SelectConfig::default());
    let cmd = plan
        .handle(Event::Scored(table(&[
            ("pick up the red block", 0.1),
            (DONE, 0.9),
        ])))
        .unwrap();
    assert!(matches!(cmd, Command::Finish(PlanState::Failed { .. })));
}

#[test]
fn failed_steps_are_retried_within_the_budget() {
    let cfg = SelectConfig {
        retries: 1,
        ..Default::default()
    };
    let (mut plan, _) = Plan::new(cfg);
    let step = table(&[("pick up the red block", 0.5), (DONE, 0.1)]);
    plan.handle(Event::Scored(step.clone())).unwrap();
    assert_eq!(
        plan.handle(Event::StepFinished(Outcome::Failed)).unwrap(),
        Command::Score
    );
    plan.handle(Event::Scored(step)).unwrap();
    let cmd = plan.handle(Event::StepFinished(Outcome::Failed)).unwrap();
    assert!(
        matches!(cmd, Command::Finish(PlanState::Failed { .. })),
        "{cmd:?}"
    );
}

#[test]
fn the_step_budget_ends_a_plan_and_cancel_ends_it_at_once() {
    let cfg = SelectConfig {
        max_steps: 2,
        ..Default::default()
    };
    let (mut plan, _) = Plan::new(cfg);
    let step = table(&[("pick up the red block", 0.5), (DONE, 0.1)]);
    for _ in 0..2 {
        plan.handle(Event::Scored(step.clone())).unwrap();
        plan.handle(Event::StepFinished(Outcome::Succeeded))
            .unwrap();
    }
    let cmd = plan.handle(Event::Scored(step.clone())).unwrap();
    assert!(
        matches!(&cmd, Command::Finish(PlanState::Failed { reason }) if reason.contains("budget")),
        "{cmd:?}"
    );
    let (mut plan, _) = Plan::new(SelectConfig::default());
    plan.handle(Event::Scored(step)).unwrap();
    assert_eq!(
        plan.handle(Event::Cancel).unwrap(),
        Command::Finish(PlanState::Cancelled)
    );
    assert!(plan
        .handle(Event::StepFinished(Outcome::Succeeded))
        .is_err());
}

#[test]
fn an_empty_table_fails_the_plan() {
    let (mut plan, _) = Plan::new(SelectConfig::default());
    let cmd = plan.handle(Event::Scored(Vec::new())).unwrap();
    assert!(matches!(cmd, Command::Finish(PlanState::Failed { .. })));
}

#[test]
fn a_block_the_plan_has_put_down_is_not_picked_again() {
    let history: Vec<String> = [
        "pick up the red block",
        "place it in the green bowl",
        "pick up the blue block",
    ]
    .map(String::from)
    .to_vec();
    assert_eq!(placed_by(&history), ["red block"]);
    let lp = CandidateLp {
        logprob: -1.0,
        tokens: 1,
        worst_gap: 0.0,
        constrained: -1.0,
    };
    let texts: Vec<String> = ["pick up the red block", "pick up the blue block", DONE]
        .map(String::from)
        .to_vec();
    let mut inputs = candidate_inputs(texts, &[lp; 3], &[1.0, 1.0, 1.0]);
    rule_out_moved(&mut inputs, &history);
    let a: Vec<f64> = inputs.iter().map(|c| c.affordance).collect();
    assert_eq!(a, [0.0, 1.0, 1.0]);
}
