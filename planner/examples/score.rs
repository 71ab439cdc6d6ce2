//! One planning step's scoring, three ways, in one process, on the same GGUF: 50
//! candidates after the planner's preamble and a step prefix.
//! - batched: on the kept preamble cache, the step prefix and the candidates' trie as
//!   one tree-attention batch (what the planner does);
//! - sequential: the same trie, one forward per node, copying the cache at branches;
//! - naive: the whole prompt (preamble, prefix, candidate) re-run for every candidate.
//!
//! `cargo run --release -p sayzen-planner --example score -- MODEL.gguf [REPS]`
//! prints p50 per method, the largest log-prob difference between them, prefill tokens/s,
//! and writes the candidates and their log-probs as JSON to `target/score-candidates.json`
//! (what `scripts/llama_reference.py` compares against).
use std::time::Instant;

use sayzen_planner::llm::{CandidateLp, Llm};
use sayzen_planner::prompt::{continuation, step_prompt, PREAMBLE};

const BLOCKS: [&str; 15] = [
    "red", "blue", "green", "yellow", "purple", "orange", "pink", "white", "black", "brown",
    "gray", "cyan", "magenta", "gold", "silver",
];

fn p50(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).ok_or("usage: score MODEL.gguf [REPS]")?;
    let reps: usize = args.get(2).map(|r| r.parse()).transpose()?.unwrap_or(5);
    let t = Instant::now();
    let mut llm = Llm::load(std::path::Path::new(path))?;
    println!("loaded {} in {:.2} s", llm.name, t.elapsed().as_secs_f64());
    let mut texts: Vec<String> = Vec::new();
    for c in BLOCKS {
        texts.push(format!("pick up the {c} block"));
    }
    for c in &BLOCKS[..14] {
        texts.push(format!("place it in the {c} bowl"));
    }
    for c in BLOCKS {
        texts.push(format!("place it on the {c} block"));
    }
    for z in ["left", "right", "top", "bottom", "middle"] {
        texts.push(format!("place it at the {z} side"));
    }
    texts.push("done".into());
    let conts: Vec<String> = texts.iter().map(|c| continuation(c)).collect();
    let toks: Vec<Vec<u32>> = conts
        .iter()
        .map(|c| llm.tokenize(c))
        .collect::<Result<_, _>>()?;
    let instruction = "put the blue block in the green bowl";
    let history = vec!["pick up the blue block".to_string()];
    let prefix = step_prompt(instruction, &history);
    let pre_toks = llm.tokenize(PREAMBLE)?;
    let prefix_toks = llm.tokenize(&prefix)?;
    println!(
        "{} candidates ({} tokens), preamble {} tokens, step prefix {} tokens",
        texts.len(),
        toks.iter().map(|t| t.len()).sum::<usize>(),
        pre_toks.len(),
        prefix_toks.len()
    );
    let t = Instant::now();
    let base = llm.prime(&pre_toks)?;
    let prefill = t.elapsed().as_secs_f64();
    println!(
        "prefill: {} tokens in {:.3} s = {:.0} tokens/s",
        pre_toks.len(),
        prefill,
        pre_toks.len() as f64 / prefill
    );

    let t = Instant::now();
    for _ in 0..5 {
        llm.extend(&base, &prefix_toks)?;
    }
    println!(
        "step prefix alone: {:.3} s",
        t.elapsed().as_secs_f64() / 5.0
    );
    let mut batched = Vec::new();
    let mut result: Vec<CandidateLp> = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        result = llm.score_after(&base, &prefix_toks, &toks)?;
        batched.push(t.elapsed().as_secs_f64());
    }
    // The step before the prefix joined the trie's batch: prefix forward, then trie.
    let mut two = Vec::new();
    let mut two_lp: Vec<CandidateLp> = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        let state = llm.extend(&base, &prefix_toks)?;
        two_lp = llm.score_detailed(&state, &toks)?;
        two.push(t.elapsed().as_secs_f64());
    }
    println!(
        "prefix forward, then trie forward: p50 {:.3} s over {reps}; largest |Δ log-prob| vs batched {:.2e}",
        p50(two),
        result
            .iter()
            .zip(&two_lp)
            .map(|(r, x)| (r.logprob - x.logprob).abs())
            .fold(0.0, f64::max)
    );
    write_json(
        &llm.name,
        &prefix,
        &conts,
        &result,
        &pre_toks,
        &prefix_toks,
        &toks,
    )?;
    if std::env::var_os("SCORE_BATCHED_ONLY").is_some() {
        println!("batched: p50 {:.3} s over {reps}", p50(batched));
        return Ok(());
    }
    let mut sequential = Vec::new();
    let mut seq: Vec<CandidateLp> = Vec::new();
    for _ in 0..reps.min(3) {
        let t = Instant::now();
        let state = llm.extend(&base, &prefix_toks)?;
        seq = llm.score_sequential(&state, &toks)?;
        sequential.push(t.elapsed().as_secs_f64());
    }
    // Naive: every candidate's whole prompt in one forward, its tokens' log-probs read
    // from the distributions along it.
    let mut naive = Vec::new();
    let mut nv = vec![0f64; toks.len()];
    for _ in 0..1 {
        let t = Instant::now();
        for (i, c) in toks.iter().enumerate() {
            let mut head = pre_toks.clone();
            head.extend(&prefix_toks);
            let mut state = llm.prime(&head)?;
            let mut total = 0f64;
            for (k, &tk) in c.iter().enumerate() {
                total += state.next_logprob(tk) as f64;
                if k + 1 < c.len() {
                    state = llm.extend(&state, &[tk])?;
                }
            }
            nv[i] = total;
        }
        naive.push(t.elapsed().as_secs_f64());
    }
    let diff = |a: &[f64]| {
        result
            .iter()
            .zip(a)
            .map(|(r, x)| (r.logprob - x).abs())
            .fold(0.0, f64::max)
    };
    let seq_lp: Vec<f64> = seq.iter().map(|c| c.logprob).collect();
    println!(
        "batched (tree attention): p50 {:.3} s over {reps}",
        p50(batched.clone())
    );
    println!(
        "sequential (one forward per trie node): p50 {:.3} s; largest |Δ log-prob| vs batched {:.2e}",
        p50(sequential.clone()),
        diff(&seq_lp)
    );
    println!(
        "naive (whole prompt per candidate): {:.3} s; largest |Δ log-prob| vs batched {:.2e}",
        p50(naive.clone()),
        diff(&nv)
    );
    println!(
        "speed-up: {:.1}x over naive, {:.1}x over sequential",
        p50(naive) / p50(batched.clone()),
        p50(sequential) / p50(batched)
    );
    let mut order: Vec<usize> = (0..texts.len()).collect();
    order.sort_by(|&a, &b| result[b].logprob.total_cmp(&result[a].logprob));
    for &i in order.iter().take(5) {
        println!("  {:8.3}  {}", result[i].logprob, texts[i]);
    }
    Ok(())
}

/// The candidates and their log-probs as JSON in `target/score-candidates.json`, what
/// `scripts/llama_reference.py` compares against.
fn write_json(
    model: &str,
    prefix: &str,
    conts: &[String],
    result: &[CandidateLp],
    pre_toks: &[u32],
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
) -> Result<(), Box<dyn std::error::Error>> {
    let prompt_tokens: Vec<u32> = pre_toks.iter().chain(prefix_toks).copied().collect();
    let json = serde_json::json!({
        "model": model,
        "prompt": format!("{PREAMBLE}{prefix}"),
        "candidates": conts,
        "logprobs": result.iter().map(|c| c.logprob).collect::<Vec<_>>(),
        "prompt_tokens": prompt_tokens,
        "candidate_tokens": toks,
    });
    std::fs::create_dir_all("target")?;
    std::fs::write(
        "target/score-candidates.json",
        serde_json::to_string_pretty(&json)?,
    )?;
    println!("wrote target/score-candidates.json");
    Ok(())
}
