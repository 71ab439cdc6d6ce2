//! Prints a generated plan corpus as JSON Lines (instruction, objects, gold plan,
//! success predicates, category), none of the given suites' sentences among them; with
//! `SAYZEN_CORPUS_SUITE=1` as an evaluation suite (what `sayzen eval` and the probe
//! example read).
//!
//! `cargo run --release -p sayzen-planner --example corpus -- N train|held-out [SEED] [SUITE.jsonl …]`

use sayzen_planner::corpus::{generate, CorpusConfig, Split};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: corpus N train|held-out [SEED] [SUITE.jsonl …]";
    let examples: usize = args.get(1).ok_or(usage)?.parse()?;
    let split = match args.get(2).map(String::as_str) {
        Some("train") => Split::Train,
        Some("held-out") => Split::HeldOut,
        _ => return Err(usage.into()),
    };
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let suites: Vec<String> = args.iter().skip(4).cloned().collect();
    let exclude = sayzen_planner::corpus::suite_sentences(&suites)?;
    let cfg = CorpusConfig {
        seed,
        examples,
        split,
    };
    let as_suite = std::env::var_os("SAYZEN_CORPUS_SUITE").is_some();
    for (i, e) in generate(&cfg, &exclude).iter().enumerate() {
        if as_suite {
            let id = format!("{}-{i:04}", e.category);
            println!("{}", e.suite_line(&id, seed.wrapping_add(i as u64)));
        } else {
            println!("{}", serde_json::to_string(e)?);
        }
    }
    Ok(())
}
