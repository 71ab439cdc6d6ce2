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
        for (c, (lp, n)) in cands.iter().zip(s) {
            println!("  {lp:8.3} ({n} tokens) {c}");
        }
    }
    Ok(())
}
