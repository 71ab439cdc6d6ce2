//! Scores a few candidate steps after a prompt with a GGUF model, and times it.
//!
//! `cargo run --release -p sayzen-planner --example score -- MODEL.gguf`
use std::time::Instant;

use sayzen_planner::llm::Llm;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: score MODEL.gguf")?;
    let t = Instant::now();
    let mut llm = Llm::load(std::path::Path::new(&path))?;
    println!("loaded in {:.2} s", t.elapsed().as_secs_f64());
    for s in [
        "pick up the blue block",
        " place it in the green bowl",
        "Robot: 1. done.\n",
        "<|im_start|>user\n12345",
    ] {
        println!("{s:?} -> {:?}", llm.tokenize(s)?);
    }
    let preamble = "Human: put the red block in the yellow bowl\nRobot: 1. pick up the red block, 2. place it in the yellow bowl, 3. done.\n";
    let t = Instant::now();
    let base = llm.prime(&llm.tokenize(preamble)?)?;
    println!(
        "preamble {} tokens in {:.3} s",
        base.len(),
        t.elapsed().as_secs_f64()
    );
    let cands: Vec<String> = [
        " pick up the blue block",
        " pick up the red block",
        " pick up the green block",
        " place it in the green bowl",
        " place it in the blue bowl",
        " done",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for prefix in [
        "Human: put the blue block in the green bowl\nRobot: 1.",
        "Human: put the blue block in the green bowl\nRobot: 1. pick up the blue block, 2.",
        "Human: put the blue block in the green bowl\nRobot: 1. pick up the blue block, 2. place it in the green bowl, 3.",
    ] {
        let f0 = llm.forwards;
        let t = Instant::now();
        let s = llm.score_texts(&base, prefix, &cands)?;
        println!("\n{prefix:?}: {} forwards, {:.3} s", llm.forwards - f0, t.elapsed().as_secs_f64());
        // Baseline in the same process: each candidate scored from scratch, the
        // preamble and the prefix run again for every one (one forward over the whole
        // text, then one per candidate token after the first).
        let t = Instant::now();
        let mut worst = 0f64;
        for (c, (lp, _)) in cands.iter().zip(&s) {
            let head = llm.tokenize(&format!("{preamble}{prefix}"))?;
            let toks = llm.tokenize(c)?;
            let mut state = llm.prime(&head)?;
            let mut total = 0f64;
            for (i, &tk) in toks.iter().enumerate() {
                total += state.next_logprob(tk) as f64;
                if i + 1 < toks.len() {
                    state = llm.extend(&state, &[tk])?;
                }
            }
            worst = worst.max((total - lp).abs());
        }
        println!(
            "  baseline (every candidate from scratch): {:.3} s; largest log-prob difference {worst:.2e}",
            t.elapsed().as_secs_f64()
        );
        for (c, (lp, n)) in cands.iter().zip(s) {
            println!("  {lp:8.3} ({n} tokens) {c}");
        }
    }
    Ok(())
}
