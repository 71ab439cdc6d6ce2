//! Plays each episode of a suite forward on the symbolic table with the language model
//! (the planner's look-ahead) and prints every chosen step with its scores: what the
//! refusal threshold is chosen from.
//!
//! `cargo run --release -p sayzen-planner --example probe -- MODEL.gguf SUITE.jsonl [sum|mean]`
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::{look_ahead, LookaheadConfig};
use sayzen_planner::prompt::{self, PREAMBLE};
use sayzen_planner::select::Normalise;
use sayzen_planner::symbolic::Symbolic;
use sayzen_schemas::{ObjectKind, ObjectState, SkillSpec, WorldState};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(model), Some(suite)) = (args.get(1), args.get(2)) else {
        return Err("usage: probe MODEL.gguf SUITE.jsonl [sum|mean]".into());
    };
    let normalise = match args.get(3).map(String::as_str) {
        Some("sum") => Normalise::Sum,
        Some("trie") => Normalise::Trie,
        _ => Normalise::Mean,
    };
    let mut scorer = StepScorer::new(Llm::load(std::path::Path::new(model))?, PREAMBLE)?;
    // The skills' own templates, as the skill actors describe them.
    let skills: Vec<SkillSpec> = ["pick", "place"]
        .iter()
        .filter_map(|name| {
            let (templates, args) = sayzen_sim::experts::templates(name)?;
            Some(SkillSpec {
                name: name.to_string(),
                templates,
                args,
                ..Default::default()
            })
        })
        .collect();
    let cfg = LookaheadConfig {
        normalise,
        refuse_gap: f64::INFINITY,
        ..Default::default()
    };
    for ep in sayzen_planner::suite::load(suite)? {
        let state = WorldState {
            objects: ep
                .scene
                .objects
                .iter()
                .map(|o| ObjectState {
                    name: o.clone(),
                    kind: if o.ends_with("bowl") {
                        ObjectKind::Bowl
                    } else {
                        ObjectKind::Block
                    },
                    color: String::new(),
                    pose: Default::default(),
                })
                .collect(),
            ..Default::default()
        };
        let texts: Vec<String> = prompt::candidates(&skills, &state)
            .into_iter()
            .map(|c| c.text)
            .collect();
        let la = look_ahead(&Symbolic::from_state(&state), &texts, &cfg, |h, t| {
            scorer.step(&ep.instruction, h, t)
        })?;
        let chosen: Vec<String> = la.steps.iter().map(|s| s.text.clone()).collect();
        let ok = ep.planning_success(&chosen, chosen.first().is_none_or(|s| s != "done"));
        let worst = la.steps.iter().map(|s| s.lp.worst_gap).fold(0.0, f64::max);
        println!(
            "{:<22} {:<18} worst gap {worst:5.2}  plan ok {ok:<5} {:?}",
            ep.id, ep.category, ep.instruction
        );
        for s in &la.steps {
            println!(
                "      {:<30} lp {:7.2} mean {:6.2} gap {:5.2} p {:.2}",
                s.text,
                s.lp.logprob,
                s.lp.logprob / s.lp.tokens as f64,
                s.lp.worst_gap,
                s.prob
            );
        }
    }
    Ok(())
}
