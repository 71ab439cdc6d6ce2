//! The look-ahead driven by scripted scores: no model.

use super::*;
use sayzen_schemas::ScoredCandidate;

fn lp(logprob: f64, worst_gap: f64) -> CandidateLp {
    CandidateLp {
        logprob,
        tokens: 1,
        worst_gap,
        constrained: logprob,
    }
}

fn texts() -> Vec<String> {
    ["pick up the red block", "place it in the green bowl", DONE]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

fn table() -> Symbolic {
    Symbolic::new(&["red block".into(), "green bowl".into()])
}

/// A scorer that prefers, at step k, the k-th of `plan` with the given gap.
fn scripted(
    plan: Vec<(&'static str, f64)>,
) -> impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, ()> {
    move |history, texts| {
        let (want, gap) = plan[history.len().min(plan.len() - 1)];
        Ok(texts
            .iter()
            .map(|t| {
                if t == want {
                    lp(-0.1, gap)
                } else {
                    lp(-5.0, 6.0)
                }
            })
            .collect())
    }
}

#[test]
fn a_plan_the_skills_can_do_goes_ahead() {
    let cfg = LookaheadConfig::default();
    let plan = vec![
        ("pick up the red block", 0.0),
        ("place it in the green bowl", 0.5),
        (DONE, 0.0),
    ];
    let la = look_ahead(&table(), &texts(), &[], &cfg, &[], scripted(plan)).unwrap();
    assert_eq!(la.refusal, None);
    let chosen: Vec<&str> = la.steps.iter().map(|s| s.text.as_str()).collect();
    assert_eq!(
        chosen,
        ["pick up the red block", "place it in the green bowl", DONE]
    );
}

#[test]
fn a_step_whose_object_is_absent_refuses_before_anything_moves() {
    let cfg = LookaheadConfig::default();
    // After the pick the model wants a purple bowl, which the table lacks.
    let plan = vec![
        ("pick up the red block", 0.0),
        ("place it in the purple bowl", 0.0),
        (DONE, 0.0),
    ];
    let absent = vec!["place it in the purple bowl".to_string()];
    let la = look_ahead(&table(), &texts(), &absent, &cfg, &[], scripted(plan)).unwrap();
    let reason = la.refusal.unwrap_or_default();
    assert!(reason.contains("step 2"), "{reason}");
    // The refusal names what is missing.
    assert!(
        reason.starts_with("refused: there is no purple bowl on the table"),
        "{reason}"
    );
    assert!(la.steps[1].absent_share > 0.9);
    // The first step's object is on the table: no share went to absent ones.
    assert_eq!(la.steps[0].absent_share, 0.0);
}

#[test]
fn descend_decides_the_kind_of_step_by_its_whole_mass() {
    use crate::select::descend;
    let row = |text: &str, score: f64| ScoredCandidate {
        text: text.into(),
        llm_logprob: 0.0,
        llm_prob: score,
        affordance: 1.0,
        score,
    };
    // "done" is the single best candidate, but placing is likelier than ending.
    let table = vec![
        row("place it in the red bowl", 0.25),
        row("place it in the blue bowl", 0.1),
        row("place it on the red block", 0.05),
        row(DONE, 0.3),
    ];
    assert_eq!(descend(&table), Some(0));
    assert_eq!(crate::select::best(&table), Some(3));
    // Within "place it in the …", the best bowl.
    let table = vec![
        row("place it in the red bowl", 0.1),
        row("place it on the blue block", 0.15),
        row("place it in the blue bowl", 0.12),
    ];
    assert_eq!(descend(&table), Some(2));
    assert_eq!(descend(&[]), None);
}

#[test]
fn done_first_refuses_and_infeasible_steps_are_never_chosen() {
    let cfg = LookaheadConfig::default();
    let la = look_ahead(
        &table(),
        &texts(),
        &[],
        &cfg,
        &[],
        scripted(vec![(DONE, 0.0)]),
    )
    .unwrap();
    assert!(la.refusal.is_some());
    // The model wants to place first; the table cannot, so it picks.
    let plan = vec![("place it in the green bowl", 0.0)];
    let la = look_ahead(&table(), &texts(), &[], &cfg, &[], scripted(plan)).unwrap();
    assert_eq!(la.steps[0].text, "pick up the red block");
}

#[test]
fn a_plan_that_never_ends_is_refused() {
    // One block, moved once: a budget of one step cannot hold pick and place.
    let cfg = LookaheadConfig {
        max_steps: 1,
        ..Default::default()
    };
    // Never "done".
    let mut k = 0;
    let score = |_: &[String], t: &[String]| -> Result<Vec<CandidateLp>, ()> {
        k += 1;
        Ok(t.iter()
            .map(|x| {
                if x == DONE {
                    lp(-9.0, 0.0)
                } else {
                    lp(-0.1, 0.0)
                }
            })
            .collect())
    };
    let la = look_ahead(&table(), &texts(), &[], &cfg, &[], score).unwrap();
    assert!(la.refusal.unwrap().contains("within 1 steps"));
}

/// Red and blue blocks beside a green bowl, and their candidates.
fn two() -> (Symbolic, Vec<String>) {
    let table = Symbolic::new(&["red block".into(), "blue block".into(), "green bowl".into()]);
    let texts = [
        "pick up the red block",
        "pick up the blue block",
        "place it in the green bowl",
        DONE,
    ]
    .map(String::from)
    .to_vec();
    (table, texts)
}

/// First a pick, the model split between the blocks as `first` says (red, blue,
/// done); then the place; then "done" once `picks` picks have been placed.
fn split(
    first: [f64; 3],
    picks: usize,
) -> impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, ()> {
    move |h, texts| {
        let placed = h.iter().filter(|s| s.starts_with("place")).count();
        let holding = h.last().is_some_and(|s| s.starts_with("pick"));
        let want: Vec<f64> = if holding {
            vec![0.01, 0.01, 0.97, 0.01]
        } else if placed >= picks {
            vec![0.01, 0.01, 0.01, 0.97]
        } else if placed == 0 {
            vec![first[0], first[1], 0.001, first[2]]
        } else {
            // The block not yet placed.
            let red_done = h.iter().any(|s| s.contains("red"));
            if red_done {
                vec![0.01, 0.97, 0.01, 0.01]
            } else {
                vec![0.97, 0.01, 0.01, 0.01]
            }
        };
        Ok(texts
            .iter()
            .zip(want)
            .map(|(_, p)| lp(p.ln(), 0.0))
            .collect())
    }
}

#[test]
fn a_set_of_actions_with_different_ends_asks_and_an_answer_pins_its_step() {
    let (table, texts) = two();
    let cfg = LookaheadConfig {
        qhat: Some(0.7),
        ..Default::default()
    };
    let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.45, 0.45, 0.1], 1)).unwrap();
    assert_eq!(la.refusal, None);
    let q = la.question.expect("a question");
    assert_eq!(q.step, 0);
    assert_eq!(
        q.options,
        ["pick up the red block", "pick up the blue block"]
    );
    assert_eq!(la.steps[0].set, q.options);
    assert!(q
        .text()
        .contains("1. pick up the red block, 2. pick up the blue block"));
    let answer = Answer {
        step: 0,
        text: "pick up the blue block".into(),
    };
    let la = look_ahead(
        &table,
        &texts,
        &[],
        &cfg,
        &[answer],
        split([0.45, 0.45, 0.1], 1),
    )
    .unwrap();
    assert_eq!((la.refusal, la.question), (None, None));
    let chosen: Vec<&str> = la.steps.iter().map(|s| s.text.as_str()).collect();
    assert_eq!(
        chosen,
        ["pick up the blue block", "place it in the green bowl", DONE]
    );
    // Without a calibration the same scores never ask.
    let la = look_ahead(
        &table,
        &texts,
        &[],
        &LookaheadConfig::default(),
        &[],
        split([0.45, 0.45, 0.1], 1),
    )
    .unwrap();
    assert_eq!(la.question, None);
}

#[test]
fn two_orders_of_one_end_are_no_question_and_done_in_the_first_set_asks_or_refuses() {
    let (table, texts) = two();
    let cfg = LookaheadConfig {
        qhat: Some(0.7),
        ..Default::default()
    };
    // Both blocks into the bowl, in either order: the same end.
    let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.5, 0.49, 0.01], 2)).unwrap();
    assert_eq!(
        (la.refusal.clone(), la.question.clone()),
        (None, None),
        "{la:?}"
    );
    assert_eq!(la.steps.len(), 5);
    // "done" likely enough to be in the first step's set beside a pick: is the pick
    // meant at all?
    let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.6, 0.0, 0.4], 1)).unwrap();
    let q = la.question.expect("a question");
    assert_eq!(q.options, ["pick up the red block"]);
    assert_eq!(q.text(), "do you mean: 1. pick up the red block?");
    // Without that question the pick goes ahead.
    let quiet = LookaheadConfig {
        ask_unsure: false,
        ..cfg.clone()
    };
    let la = look_ahead(&table, &texts, &[], &quiet, &[], split([0.6, 0.0, 0.4], 1)).unwrap();
    assert_eq!((la.refusal, la.question), (None, None));
    // "done" the likeliest: refused.
    let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.3, 0.0, 0.7], 1)).unwrap();
    assert!(
        la.refusal
            .as_deref()
            .is_some_and(|r| r.contains("\"done\"")),
        "{la:?}"
    );
}

#[test]
fn a_plan_that_fills_a_bowl_past_what_it_holds_is_refused_with_the_reason() {
    // Ten steps and "done" fit.
    let cfg = LookaheadConfig {
        max_steps: 12,
        ..LookaheadConfig::default()
    };
    let colours = ["red", "blue", "green", "yellow", "pink"];
    let mut objects: Vec<String> = colours.iter().map(|c| format!("{c} block")).collect();
    objects.push("gray bowl".into());
    let mut texts: Vec<String> = colours
        .iter()
        .map(|c| format!("pick up the {c} block"))
        .collect();
    texts.push("place it in the gray bowl".into());
    texts.push(DONE.into());
    // Every block into the gray bowl, one after another: the fifth is one too many.
    let mut plan: Vec<(&'static str, f64)> = Vec::new();
    for t in ["red", "blue", "green", "yellow", "pink"] {
        plan.push((
            Box::leak(format!("pick up the {t} block").into_boxed_str()),
            0.0,
        ));
        plan.push(("place it in the gray bowl", 0.0));
    }
    plan.push((DONE, 0.0));
    let la = look_ahead(
        &Symbolic::new(&objects),
        &texts,
        &[],
        &cfg,
        &[],
        scripted(plan.clone()),
    )
    .unwrap();
    let reason = la.refusal.unwrap_or_default();
    assert_eq!(
        reason,
        "refused: the gray bowl already holds 4 blocks, as many as a bowl holds here"
    );
    assert_eq!(
        la.steps.len(),
        10,
        "it refuses at the fifth place, before anything moves"
    );
    // Four blocks go ahead.
    let four: Vec<(&'static str, f64)> = plan[..8].iter().copied().chain([(DONE, 0.0)]).collect();
    let objects4: Vec<String> = objects
        .iter()
        .filter(|o| *o != "pink block")
        .cloned()
        .collect();
    let la = look_ahead(
        &Symbolic::new(&objects4),
        &texts,
        &[],
        &cfg,
        &[],
        scripted(four),
    )
    .unwrap();
    assert_eq!(la.refusal, None);
}
