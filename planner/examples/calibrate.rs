//! Calibrates the planner's prediction sets (KnowNo, [`sayzen_planner::conformal`]) on
//! a split of the generated corpus that training never saw, and measures their coverage
//! on a second such split (validation) and on the held-out constructions.
//!
//! `cargo run --release -p sayzen-planner --example calibrate -- MODEL.gguf ADAPTER EPSILON N_CAL N_VAL OUT.json [TRAIN_EXAMPLES]`
//!
//! The calibration and validation splits are the training half of the grammar with
//! other seeds (1000 and 2000), without the ambiguous kind (whose right step is the
//! user's to say), none of their sentences in the suites or in the adapter's own
//! training examples (`TRAIN_EXAMPLES`, default 2400, seed 0, as `sayzen train
//! --planner` drew them). Each example is scored with its gold steps as the history.
//! Prints the coverage per kind and writes the calibration to `OUT.json` (the planner
//! reads `<adapter>.conformal.json`).

use std::collections::{BTreeMap, BTreeSet};

use sayzen_planner::conformal::{self, Calibration};
use sayzen_planner::corpus::{self, CorpusConfig, Example, Split};
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::prompt::{self, Format};
use sayzen_planner::select::Normalise;
use sayzen_planner::suite::scene_state;
use sayzen_planner::tune::Adapter;

type Error = Box<dyn std::error::Error>;

/// The suites' sentences (this repository's and the shared ones).
fn suites() -> Result<BTreeSet<String>, Error> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut paths = Vec::new();
    for dir in [root.join("suites"), root.join("../shared/suites")] {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if e.path().extension().is_some_and(|x| x == "jsonl") {
                paths.push(e.path().display().to_string());
            }
        }
    }
    paths.sort();
    Ok(corpus::suite_sentences(&paths)?)
}

fn draw(seed: u64, n: usize, split: Split, exclude: &BTreeSet<String>) -> Vec<Example> {
    let cfg = CorpusConfig {
        seed,
        examples: n * 9 / 8 + 8,
        split,
    };
    corpus::generate(&cfg, exclude)
        .into_iter()
        .filter(|e| e.category != "ambiguous")
        .take(n)
        .collect()
}

/// Each example's nonconformity, with its kind.
fn scores(
    scorer: &mut StepScorer,
    examples: &[Example],
) -> Result<Vec<(&'static str, f64)>, Error> {
    let skills = prompt::skill_specs(&["pick", "place"]);
    let mut out = Vec::new();
    for (i, ex) in examples.iter().enumerate() {
        let texts: Vec<String> = prompt::candidates(&skills, &scene_state(&ex.objects), false)
            .into_iter()
            .map(|c| c.text)
            .collect();
        let s = conformal::example_score(ex, &texts, Normalise::Trie, |h, t| {
            scorer.step(&ex.objects, &ex.instruction, h, t)
        })?;
        if i % 50 == 0 {
            eprintln!("{i}/{}", examples.len());
        }
        out.push((ex.category, s));
    }
    Ok(out)
}

fn report(name: &str, s: &[(&str, f64)], qhat: f64) {
    let all: Vec<f64> = s.iter().map(|x| x.1).collect();
    println!(
        "{name}: coverage {:.3} on {} examples",
        conformal::coverage(&all, qhat),
        all.len()
    );
    let mut by: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for (c, x) in s {
        by.entry(c).or_default().push(*x);
    }
    for (c, xs) in by {
        println!(
            "    {c:<12} {:.3} ({})",
            conformal::coverage(&xs, qhat),
            xs.len()
        );
    }
}

fn main() -> Result<(), Error> {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: calibrate MODEL.gguf ADAPTER EPSILON N_CAL N_VAL OUT.json [TRAIN_EXAMPLES]";
    let [_, model, adapter_path, eps, ncal, nval, out, ..] = a.as_slice() else {
        return Err(usage.into());
    };
    let epsilon: f64 = eps.parse()?;
    let (ncal, nval): (usize, usize) = (ncal.parse()?, nval.parse()?);
    let trained: usize = a.get(7).map(|s| s.parse()).transpose()?.unwrap_or(2400);
    let mut llm = Llm::load(std::path::Path::new(model))?;
    let adapter = Adapter::load(std::path::Path::new(adapter_path))?;
    llm.apply_adapter(&adapter)?;
    let format = Format::parse(&adapter.format).ok_or("unknown prompt format")?;
    let mut scorer = StepScorer::new(llm, format)?;
    let mut exclude = suites()?;
    let train = corpus::generate(
        &CorpusConfig {
            seed: 0,
            examples: trained,
            split: Split::Train,
        },
        &exclude,
    );
    exclude.extend(train.iter().map(|e| corpus::normalise(&e.instruction)));
    let cal = draw(1000, ncal, Split::Train, &exclude);
    exclude.extend(cal.iter().map(|e| corpus::normalise(&e.instruction)));
    let val = draw(2000, nval, Split::Train, &exclude);
    let held = draw(3000, nval, Split::HeldOut, &exclude);
    let cal_s = scores(&mut scorer, &cal)?;
    let all: Vec<f64> = cal_s.iter().map(|x| x.1).collect();
    let qhat = conformal::qhat(&all, epsilon);
    println!(
        "epsilon {epsilon}: qhat {qhat:.4} (sets keep p >= {:.4}) from {} examples",
        1.0 - qhat,
        all.len()
    );
    report("calibration", &cal_s, qhat);
    let val_s = scores(&mut scorer, &val)?;
    report("validation", &val_s, qhat);
    let held_s = scores(&mut scorer, &held)?;
    report("held-out constructions", &held_s, qhat);
    // Every score, to see other coverages without scoring again.
    let dump = serde_json::json!({"calibration": cal_s, "validation": val_s, "held_out": held_s});
    std::fs::write(format!("{out}.scores.json"), dump.to_string())?;
    let sha = |p: &str| -> Result<String, Error> {
        use sha2::Digest;
        Ok(format!("{:x}", sha2::Sha256::digest(std::fs::read(p)?)))
    };
    Calibration {
        epsilon,
        qhat,
        examples: all.len(),
        adapter_sha256: sha(adapter_path)?,
        base_sha256: sha(model)?,
        normalise: "trie".into(),
    }
    .save(std::path::Path::new(out))?;
    println!("wrote {out}");
    Ok(())
}
