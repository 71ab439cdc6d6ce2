//! The look-ahead with the real SmolLM2 (fetched like every model): a feasible
//! instruction is planned in full before anything moves, and one that names an object
//! the table lacks is refused. Sentences from our own tune suite, not the dev suite.
use sayzen::cmd::PlannerArgs;
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::{look_ahead_state, LookaheadConfig};
use sayzen_planner::prompt::{self, Format};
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
        &[],
        |h, t| scorer.step(&objects, instruction, h, t),
    )
    .expect("scoring");
    (la.steps.into_iter().map(|s| s.text).collect(), la.refusal)
}

#[test]
fn the_look_ahead_plans_what_it_can_and_refuses_absent_objects() {
    let model = PlannerArgs::default().model_path().expect("SmolLM2");
    let llm = Llm::load(&model).expect("load");
    let mut scorer = StepScorer::new(llm, Format::FewShot).expect("preamble");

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
    assert!(
        reason.starts_with("refused: there is no orange bowl on the table"),
        "{steps:?}: {reason}"
    );

    // Nothing a skill can do: "done" first.
    let (steps, refusal) = plan(&mut scorer, "tell me a joke", &["red bowl", "blue block"]);
    assert_eq!(steps.first().map(String::as_str), Some("done"));
    assert!(refusal.is_some());
}

/// The planner's step runs the step's prefix and the candidates' trie as one forward;
/// its scores are those of the prefix run first and the trie after it (up to the order
/// of float sums in larger products, 10⁻³; with the integer kernels, whose activations
/// are rounded to about 1/32,000 of their block's largest, a float sum that differs can
/// move a rounding: 10⁻²), and larger candidate sets fall back to that.
#[test]
fn one_forward_for_prefix_and_trie_scores_as_two() {
    let model = PlannerArgs::default().model_path().expect("SmolLM2");
    let mut llm = Llm::load(&model).expect("load");
    let base = llm
        .prime(&llm.tokenize(prompt::PREAMBLE).expect("tokens"))
        .expect("preamble");
    let head = llm
        .tokenize(&prompt::step_prompt(
            "stack the yellow block on the green one",
            &["pick up the yellow block".to_string()],
        ))
        .expect("tokens");
    let texts = [
        "pick up the green block",
        "place it on the green block",
        "place it in the red bowl",
        "place it on the left side",
        "done",
    ];
    let cands: Vec<Vec<u32>> = texts
        .iter()
        .map(|t| llm.tokenize(&prompt::continuation(t)).expect("tokens"))
        .collect();
    let before = llm.forwards;
    let one = llm.score_after(&base, &head, &cands).expect("one forward");
    assert_eq!(llm.forwards - before, 1);
    let state = llm.extend(&base, &head).expect("prefix");
    let two = llm.score_detailed(&state, &cands).expect("trie");
    let tol = if llm.kernel().is_int8() { 1e-2 } else { 1e-3 };
    for ((a, b), t) in one.iter().zip(&two).zip(texts) {
        assert!((a.logprob - b.logprob).abs() < tol, "{t}: {a:?} vs {b:?}");
        assert!((a.constrained - b.constrained).abs() < tol, "{t}");
        assert_eq!(a.tokens, b.tokens);
    }
    let best = |v: &[sayzen_planner::llm::CandidateLp]| {
        (0..v.len())
            .max_by(|&i, &j| v[i].logprob.total_cmp(&v[j].logprob))
            .expect("candidates")
    };
    assert_eq!(best(&one), best(&two));

    // More tokens than one batch holds: the prefix first, then groups.
    let many: Vec<Vec<u32>> = (0..sayzen_planner::llm::MAX_BATCH_NODES / cands[0].len() + 1)
        .map(|_| cands[0].clone())
        .collect();
    let before = llm.forwards;
    let grouped = llm.score_after(&base, &head, &many).expect("groups");
    assert!(llm.forwards - before >= 3, "prefix and at least two groups");
    assert!(grouped
        .iter()
        .all(|c| (c.logprob - two[0].logprob).abs() < tol));
}

/// The shipped adapter (`sayzen train --planner`), as `sayzen run` loads it: several
/// steps from one sentence, a zone in other words, and a refusal from the model's own
/// scores. The two sentences are the issue's; no generated sentence has their verbs.
#[test]
fn the_tuned_planner_decomposes_and_refuses() {
    let args = PlannerArgs::default();
    let model = args.model_path().expect("SmolLM2");
    let sha = sayzen_skills::models::sha256_file(&model).expect("hash");
    let (_, adapter) = args
        .adapter(&sha)
        .expect("adapter")
        .expect("the shipped adapter fits SmolLM2");
    let mut llm = Llm::load(&model).expect("load");
    llm.apply_adapter(&adapter).expect("merge");
    let format = Format::parse(&adapter.format).expect("format");
    let mut scorer = StepScorer::new(llm, format).expect("preamble");
    let tuned = LookaheadConfig::default().for_format(format);
    let mut plan = |instruction: &str, objects: &[&str]| {
        let objects: Vec<String> = objects.iter().map(|o| o.to_string()).collect();
        let la = look_ahead_state(
            &prompt::skill_specs(&["pick", "place"]),
            &scene_state(&objects),
            true,
            &tuned,
            &[],
            |h, t| scorer.step(&objects, instruction, h, t),
        )
        .expect("scoring");
        let steps: Vec<String> = la.steps.into_iter().map(|s| s.text).collect();
        (steps, la.refusal)
    };

    let (steps, refusal) = plan(
        "gather all the blocks in the yellow bowl",
        &["red block", "blue block", "green block", "yellow bowl"],
    );
    assert_eq!(refusal, None, "{steps:?}");
    let mut picked: Vec<&str> = steps
        .iter()
        .filter_map(|s| s.strip_prefix("pick up the "))
        .collect();
    picked.sort_unstable();
    assert_eq!(
        picked,
        ["blue block", "green block", "red block"],
        "{steps:?}"
    );
    assert_eq!(
        steps
            .iter()
            .filter(|s| *s == "place it in the yellow bowl")
            .count(),
        3,
        "{steps:?}"
    );

    let (steps, refusal) = plan(
        "push the green block to the far side of the table",
        &["green block", "red block", "blue bowl"],
    );
    assert_eq!(refusal, None, "{steps:?}");
    assert_eq!(
        steps,
        [
            "pick up the green block",
            "place it on the far side",
            "done"
        ]
    );

    let (steps, refusal) = plan(
        "put the purple block in the blue bowl",
        &["green block", "red block", "blue bowl"],
    );
    assert!(refusal.is_some(), "{steps:?}");
}
