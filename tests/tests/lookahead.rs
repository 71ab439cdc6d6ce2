//! The look-ahead with the real SmolLM2 (fetched like every model): a feasible
//! instruction is planned in full before anything moves, and one that names an object
//! the table lacks is refused. Sentences from our own tune suite, not the dev suite.
use sayzen::plan_cli::PlannerArgs;
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::{look_ahead_state, LookaheadConfig};
use sayzen_planner::prompt::{self, PREAMBLE};
use sayzen_planner::suite::scene_state;

/// The look-ahead's steps and verdict for `instruction` on a table of `objects`.
fn plan(
    scorer: &mut StepScorer,
    instruction: &str,
    objects: &[&str],
) -> (Vec<String>, Option<String>) {
    let objects: Vec<String> = objects.iter().map(|o| o.to_string()).collect();
    let la = look_ahead_state(
        &prompt::skill_specs(&["pick", "place"]),
        &scene_state(&objects),
        true,
        &LookaheadConfig::default(),
        |h, t| scorer.step(instruction, h, t),
    )
    .expect("scoring");
    (la.steps.into_iter().map(|s| s.text).collect(), la.refusal)
}

#[test]
fn the_look_ahead_plans_what_it_can_and_refuses_absent_objects() {
    let model = PlannerArgs::default().model_path().expect("SmolLM2");
    let llm = Llm::load(&model).expect("load");
    let mut scorer = StepScorer::new(llm, PREAMBLE).expect("preamble");

    let (steps, refusal) = plan(
        &mut scorer,
        "place the green block into the red bowl",
        &["yellow block", "red bowl", "yellow bowl", "green block"],
    );
    assert_eq!(refusal, None, "{steps:?}");
    assert_eq!(
        steps,
        [
            "pick up the green block",
            "place it in the red bowl",
            "done"
        ]
    );

    // No orange bowl on the table: refused at the place, before anything moved.
    let (steps, refusal) = plan(
        &mut scorer,
        "put the blue block in the orange bowl",
        &["blue block", "green block", "blue bowl"],
    );
    let reason = refusal.unwrap_or_default();
    assert!(reason.contains("not on the table"), "{steps:?}: {reason}");

    // Nothing a skill can do: "done" first.
    let (steps, refusal) = plan(&mut scorer, "tell me a joke", &["red bowl", "blue block"]);
    assert_eq!(steps.first().map(String::as_str), Some("done"));
    assert!(refusal.is_some());
}
