//! Plays each episode of a suite forward on the symbolic table with the language model
//! (the planner's look-ahead) and prints every chosen step with its scores: what the
//! refusal threshold is chosen from.
//!
//! `cargo run --release -p sayzen-planner --example probe -- MODEL.gguf SUITE.jsonl [sum|mean|trie] [PREAMBLE.txt|-] [absent] [best|descend]`
//! (with `SAYZEN_ADAPTER=FILE`: the model tuned by that adapter, in its prompt format;
//! with `SAYZEN_CALIBRATION=FILE` as well: the calibrated prediction sets, which refuse
//! and ask as the planner does, a user answering towards the episode's predicates)
//!
//! Each line gives the episode's largest share of probability on absent objects (with
//! `absent`), whether the plan is right, and a tally per category and per construction
//! (refusals: "done" first, a share over the threshold, or "done" in the first step's
//! set; asked: the look-ahead asked at least once).
use sayzen_planner::conformal::Calibration;
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::{look_ahead_state, Answer, Lookahead, LookaheadConfig};
use sayzen_planner::prompt::{self, Format};
use sayzen_planner::select::Normalise;
use sayzen_planner::tune::Adapter;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(model), Some(suite)) = (args.get(1), args.get(2)) else {
        return Err(
            "usage: probe MODEL.gguf SUITE.jsonl [sum|mean|trie] [PREAMBLE.txt] [absent]".into(),
        );
    };
    let normalise = match args.get(3).map(String::as_str) {
        Some("sum") => Normalise::Sum,
        Some("trie") => Normalise::Trie,
        _ => Normalise::Mean,
    };
    // Candidates naming absent objects too (`absent` as the fifth argument).
    let absent = args.get(5).is_some_and(|a| a == "absent");
    let choose = match args.get(6).map(String::as_str) {
        Some("descend") => sayzen_planner::select::Choose::Descend,
        _ => sayzen_planner::select::Choose::Best,
    };
    let (mut scorer, format) = scorer(model, args.get(4))?;
    let qhat = match std::env::var("SAYZEN_CALIBRATION") {
        Ok(path) => Some(Calibration::load(std::path::Path::new(&path))?.qhat),
        Err(_) => None,
    };
    // The skills' own templates, as the skill actors describe them.
    let skills = prompt::skill_specs(&["pick", "place"]);
    let tuned = LookaheadConfig::default().for_format(format);
    let cfg = LookaheadConfig {
        normalise,
        choose,
        // Played to the end, so that the shares are seen whatever the threshold.
        refuse_absent: f64::INFINITY,
        qhat,
        // `SAYZEN_ASK_UNSURE=0`: no "do you mean …?" when "done" shares the first set.
        ask_unsure: std::env::var("SAYZEN_ASK_UNSURE").map_or(true, |v| v != "0"),
        ..Default::default()
    };
    // The constructions of a generated suite's lines.
    let text = std::fs::read_to_string(suite)?;
    let constructions: Vec<String> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["construction"].as_str().map(str::to_string))
                .unwrap_or_else(|| "-".into())
        })
        .collect();
    // Per category and per construction: right, episodes, feasible refused, asked.
    let mut tally = std::collections::BTreeMap::<String, [u32; 4]>::new();
    let mut by_way = std::collections::BTreeMap::<String, [u32; 4]>::new();
    for (ep, way) in sayzen_planner::suite::load(suite)?
        .iter()
        .zip(&constructions)
    {
        let (la, answers) = play(&mut scorer, &skills, &cfg, absent, ep)?;
        let asked = !answers.is_empty() || la.question.is_some();
        let chosen: Vec<String> = la.steps.iter().map(|s| s.text.clone()).collect();
        let worst = la.steps.iter().map(|s| s.lp.worst_gap).fold(0.0, f64::max);
        let absent_max = la.steps.iter().map(|s| s.absent_share).fold(0.0, f64::max);
        let refused = la.steps.first().is_none_or(|s| s.text == "done")
            || absent_max > tuned.refuse_absent
            || la
                .refusal
                .as_ref()
                .is_some_and(|r| r.contains("likely first step"))
            || la.question.is_some();
        let ok = ep.planning_success(&chosen, refused) && (asked || !ep.expects_question());
        for t in [
            tally.entry(ep.category.clone()).or_default(),
            by_way
                .entry(format!("{} / {way}", ep.category))
                .or_default(),
        ] {
            t[1] += 1;
            t[3] += u32::from(asked);
            if ep.expects_refusal() {
                t[0] += u32::from(refused);
            } else {
                t[0] += u32::from(ok && !refused);
                t[2] += u32::from(refused);
            }
        }
        println!(
            "{:<22} {:<18} worst gap {worst:5.2} absent {absent_max:.3} asked {asked:<5} plan ok {ok:<5} {:?}",
            ep.id, ep.category, ep.instruction
        );
        print_steps(&la);
    }
    for (c, [ok, n, false_refusals, asked]) in by_way.iter().chain(&tally) {
        println!("{c:<40} {ok}/{n} right, {false_refusals} feasible refused, {asked} asked");
    }
    Ok(())
}

/// The look-ahead of episode `ep`, a user answering each question (at most four) with the
/// option that brings its predicates one step nearer; and the answers given.
fn play(
    scorer: &mut StepScorer,
    skills: &[sayzen_schemas::SkillSpec],
    cfg: &LookaheadConfig,
    absent: bool,
    ep: &sayzen_planner::suite::Episode,
) -> Result<(Lookahead, Vec<Answer>), Box<dyn std::error::Error>> {
    let state = sayzen_planner::suite::scene_state(&ep.scene.objects);
    let mut answers: Vec<Answer> = Vec::new();
    loop {
        let la = look_ahead_state(skills, &state, absent, cfg, &answers, |h, t| {
            scorer.step(&ep.scene.objects, &ep.instruction, h, t)
        })?;
        match &la.question {
            Some(q) if answers.len() < 4 => match ep.answer_for(&q.history, &q.options) {
                Some(k) => answers.push(Answer {
                    step: q.step,
                    text: q.options[k].clone(),
                }),
                None => return Ok((la, answers)),
            },
            _ => return Ok((la, answers)),
        }
    }
}

/// Every chosen step of `la` with its scores and set.
fn print_steps(la: &Lookahead) {
    for s in &la.steps {
        println!(
            "      {:<30} lp {:7.2} mean {:6.2} gap {:5.2} p {:.2} absent {:.2} set {:?}",
            s.text,
            s.lp.logprob,
            s.lp.logprob / s.lp.tokens as f64,
            s.lp.worst_gap,
            s.prob,
            s.absent_share,
            s.set
        );
    }
}

/// The model's scorer: tuned by `SAYZEN_ADAPTER=FILE` (merged, prompting in its format)
/// or the base model's few-shot; with the `preamble` file in place of the format's own
/// (to compare prompts; `-` or none: the shipped one).
fn scorer(
    model: &str,
    preamble: Option<&String>,
) -> Result<(StepScorer, Format), Box<dyn std::error::Error>> {
    let mut llm = Llm::load(std::path::Path::new(model))?;
    let format = match std::env::var("SAYZEN_ADAPTER") {
        Ok(path) => {
            let adapter = Adapter::load(std::path::Path::new(&path))?;
            llm.apply_adapter(&adapter)?;
            Format::parse(&adapter.format).ok_or("the adapter's prompt format is unknown")?
        }
        Err(_) => Format::FewShot,
    };
    let preamble = match preamble {
        Some(path) if path != "-" => std::fs::read_to_string(path)?,
        _ => format.preamble().to_string(),
    };
    Ok((StepScorer::with_preamble(llm, format, &preamble)?, format))
}
