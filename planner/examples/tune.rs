//! Trains a planner adapter on generated plans and prints the loss per step: a quick
//! look at the training speed (`sayzen train --planner` is the command users run).
//!
//! `cargo run --release -p sayzen-planner --example tune -- MODEL.gguf EXAMPLES STEPS [RANK] [OUT.safetensors]`
use std::collections::BTreeSet;
use std::time::Instant;

use sayzen_planner::corpus::{generate, CorpusConfig, Split};
use sayzen_planner::llm::Llm;
use sayzen_planner::prompt::Format;
use sayzen_planner::tune::{self, TuneConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(model) = args.get(1) else {
        return Err("usage: tune MODEL.gguf EXAMPLES STEPS [RANK] [OUT]".into());
    };
    let n: usize = args.get(2).map_or(Ok(200), |s| s.parse())?;
    let steps: usize = args.get(3).map_or(Ok(10), |s| s.parse())?;
    let rank: usize = args.get(4).map_or(Ok(8), |s| s.parse())?;
    let layers: usize = std::env::var("LAYERS").map_or(Ok(30), |s| s.parse())?;
    let mut llm = Llm::load(std::path::Path::new(model))?;
    let mut exclude = BTreeSet::new();
    for suite in ["../shared/suites/dev.jsonl", "suites/tune.jsonl"] {
        for ep in sayzen_planner::suite::load(suite)? {
            exclude.insert(sayzen_planner::corpus::normalise(&ep.instruction));
        }
    }
    let ex = generate(
        &CorpusConfig {
            seed: 1,
            examples: n,
            split: Split::Train,
        },
        &exclude,
    );
    let seqs: Vec<_> = ex
        .iter()
        .map(|e| tune::sequence(&llm, Format::Scene, e))
        .collect::<Result<_, _>>()?;
    let toks: usize = seqs.iter().map(|s| s.tokens.len()).sum();
    println!("{} sequences, {toks} tokens", seqs.len());
    let held = generate(
        &CorpusConfig {
            seed: 2,
            examples: 40,
            split: Split::HeldOut,
        },
        &exclude,
    );
    let held: Vec<_> = held
        .iter()
        .map(|e| tune::sequence(&llm, Format::Scene, e))
        .collect::<Result<_, _>>()?;
    let t = Instant::now();
    println!(
        "held-out loss before {:.3} ({:.1} s)",
        tune::mean_loss(&llm, Format::Scene, &held, 640)?,
        t.elapsed().as_secs_f64()
    );
    let cfg = TuneConfig {
        steps,
        rank,
        layers,
        ..Default::default()
    };
    let t = Instant::now();
    let adapter = tune::train(&llm, &seqs, Format::Scene, &cfg, &mut |s| {
        println!(
            "step {:4} loss {:.3} targets {:4} lr {:.5} {:.1} s",
            s.step,
            s.loss,
            s.targets,
            s.lr,
            t.elapsed().as_secs_f64()
        )
    })?;
    println!("{} parameters", adapter.parameters());
    if let Some(out) = args.get(5) {
        adapter.save(std::path::Path::new(out))?;
    }
    llm.apply_adapter(&adapter)?;
    let t = Instant::now();
    println!(
        "held-out loss after {:.3} ({:.1} s)",
        tune::mean_loss(&llm, Format::Scene, &held, 640)?,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
